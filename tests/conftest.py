import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # LQR designs: ~1 ms single-threaded

import pytest  # noqa: E402


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    """One app server per test module, on 127.0.0.1 and a free port, exporting into a temp folder."""
    from quadsim_app.server import create_app

    a = create_app("127.0.0.1", 0, exports_dir=tmp_path_factory.mktemp("exports"), render_timeout_s=0.5,
                   ghost_settle_s=0.0)
    yield a
    a.stop()


@pytest.fixture
def tab(app):
    """A connected tab: (client, session) with its first result applied."""
    from apphelpers import new_session
    from headless import HeadlessClient

    before = set(app.sessions)
    client = HeadlessClient(app.port, record=True)
    yield client, new_session(app, before)
    client.close()


def pytest_terminal_summary(terminalreporter):
    """Which pinned comparisons ran bit-exact and which by measured tolerance (tests/numerics.py)."""
    try:
        from numerics import REPORT, fingerprint
    except ImportError:
        return
    if not REPORT:
        return
    tr = terminalreporter
    tr.write_sep("-", "numerics: pinned results")
    fp = fingerprint()
    tr.write_line(f"fingerprint: {fp['cpu_model']} ({fp['machine']}), kernel target {fp['kernel_target']}, "
                  f"BLAS {fp['blas']}; numpy {fp['numpy']}, scipy {fp['scipy']}, numba {fp['numba']}, "
                  f"control {fp['control']}")
    for what, mode, detail in REPORT:
        tr.write_line(f"{what}: {mode}: {detail}")
