"""The learners' parameters in the protocols and the 2-D settings are what
scripts/fit_learner_parameters.py fits (on the authors' recorded study when it is
available at ../shared/data, as in CI, and on the 2-D world's development seeds)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from study.design import load_design
from study.planar.experiment import SimulationSettings

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "fit_learner_parameters.py"
AUTHORS = ROOT.parent / "shared" / "data" / "iact_control"


def _run(*args: str) -> str:
    return subprocess.run([sys.executable, str(SCRIPT), *args], check=True, capture_output=True,
                          text=True, cwd=ROOT).stdout


def _values(out: str) -> dict[str, float]:
    return {m[1]: float(m[2]) for m in re.finditer(r"^(\w+) = ([0-9.eE+-]+)$", out, re.M)}


def _fit(*args: str) -> dict[str, float]:
    return _values(_run(*args))


@pytest.mark.skipif(not AUTHORS.is_dir(), reason="the authors' recorded study is not here")
def test_protocol_values_are_the_fit_on_the_recorded_study():
    out = _run("--authors", str(AUTHORS))
    fitted = _values(out)
    # the README's reason for a filter that carries over corrections: on the recorded
    # pushes it predicts the scores within a correction better than one that restarts
    carried, restarted = map(float, re.search(
        r"carried over, tau = [0-9.]+: ([0-9.]+); restarted at each correction, "
        r"tau = [0-9.]+: ([0-9.]+)", out).groups())
    assert carried == pytest.approx(0.0230, abs=5e-5) and restarted == pytest.approx(0.0245,
                                                                                    abs=5e-5)
    for name in ("hri2018-learners.toml", "hri2018-all-learners.toml"):
        learner = load_design(ROOT / "protocol" / name).learner
        assert learner.bayesian.correction_gap == pytest.approx(fitted["correction_gap"])
        assert learner.bayesian.rationality == pytest.approx(fitted["rationality"], abs=0.05)
        assert learner.filtered.time_constant == pytest.approx(fitted["time_constant"], abs=0.05)


def test_planar_values_are_the_fit_on_development_seeds():
    fitted = _fit("--planar")
    settings = SimulationSettings()
    assert settings.bayesian.rationality == pytest.approx(fitted["rationality"], abs=0.5)
    assert settings.filtered.time_constant == pytest.approx(fitted["time_constant"], abs=0.005)
