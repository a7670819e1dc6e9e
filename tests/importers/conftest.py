import pytest
from iact_data import iact_root  # noqa: F401  (the fixture, for every test here)


@pytest.fixture(scope="session")
def whole_study(iact_root, tmp_path_factory):  # noqa: F811
    """The whole recorded study (participants 0-8, 72 trials) imported once for the tests
    that need all of it (about 15 s on a 2 GHz core): (ImportResult, sessions folder).
    Read-only: a test that changes sessions imports its own."""
    from study.importers.iact_control import import_iact_control

    out = tmp_path_factory.mktemp("iact-whole") / "sessions"
    return import_iact_control(iact_root, out), out
