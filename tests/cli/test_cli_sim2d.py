"""``phri sim2d``: the table, the JSON schema of the issue, the figures, bad input."""

import json

import pytest

from phri import main


def test_json_schema_and_stdout(tmp_path, capsys):
    out = tmp_path / "noisy.json"
    assert main(["sim2d", "--human", "noisy", "--runs", "12", "--seed", "3",
                 "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    for text in ("all_at_once", "one_at_a_time_exact", "bayesian", "filtered",
                 "filtered_agreement", "confidence", "human weight path",
                 "steps with interaction"):
        assert text in printed
    document = json.loads(out.read_text())
    assert (document["human"], document["runs"], document["seed"]) == ("noisy", 12, 3)
    assert set(document["strategies"]) == {"all_at_once", "one_at_a_time", "one_at_a_time_exact",
                                           "bayesian", "filtered", "filtered_agreement",
                                           "confidence"}
    for entry in document["strategies"].values():
        assert set(entry["path_length_per_feature"]) == {"table", "human"}
        assert set(entry["theta_final"]) == {"table", "human"}
        assert 0 <= entry["interaction_steps"] <= 9
        low, high = entry["path_length_ci"]
        assert low <= entry["path_length"] <= high
        # The total path is at least as long as its longest per-weight path.
        assert entry["path_length"] >= max(entry["path_length_per_feature"].values()) - 1e-12
    aao, oat = document["strategies"]["all_at_once"], document["strategies"]["one_at_a_time"]
    assert oat["path_length_per_feature"]["human"] < aao["path_length_per_feature"]["human"]


def test_same_seed_same_json(tmp_path):
    paths = [tmp_path / "a.json", tmp_path / "b.json"]
    for path in paths:
        main(["sim2d", "--human", "noisy", "--runs", "4", "--json", str(path)])
    assert paths[0].read_text() == paths[1].read_text()


def test_figures_are_written(tmp_path):
    assert main(["sim2d", "--human", "optimal", "--runs", "3", "--figures",
                 str(tmp_path / "figs")]) == 0
    for suffix in ("png", "pdf"):
        written = tmp_path / "figs" / f"fig2_sim2d_optimal.{suffix}"
        assert written.stat().st_size > 1000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--human", "noisy", "--runs", "0"], "--runs"),
        (["--human", "noisy", "--seed", "-1"], "--seed"),
        (["--human", "noisy", "--json", "/nonexistent/dir/x.json"], "does not exist"),
    ],
)
def test_bad_input_is_a_clear_error(argv, message, capsys):
    assert main(["sim2d", *argv]) == 2
    assert message in capsys.readouterr().err


def test_unknown_human_is_rejected(capsys):
    with pytest.raises(SystemExit):
        main(["sim2d", "--human", "sloppy"])
    assert "invalid choice" in capsys.readouterr().err
