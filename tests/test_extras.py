"""The core install and its extras: what needs an extra names it (exit 2, one line), never a
traceback; a core install (numpy, scipy, control, numba and what they need, nothing else) flies
`quadsim run` and `quadsim montecarlo`.

The core environment is real: a fresh virtual environment whose only packages are the core
dependencies' closure (read from the installed metadata of quadsim and of each dependency),
linked from the test environment, with this checkout on its path; `import viser` fails there."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from quadsim.extras import MissingExtra, available, require

REPO = Path(__file__).resolve().parents[1]


def test_require_names_the_extra():
    with pytest.raises(MissingExtra, match=r"thing needs no_such_module_xyz, which is not installed: "
                                           r"pip install 'quadsim\[sweep\]'"):
        require("no_such_module_xyz", "sweep", "thing")
    with pytest.raises(MissingExtra):
        require("no_such_package_xyz.sub", "tune", "thing")
    assert require("json", "x", "y") is json
    assert available("json") and not available("no_such_module_xyz")


def test_importing_quadsim_leaves_the_environment_alone():
    code = ("import os; before = dict(os.environ); import quadsim, quadsim.cli, quadsim.simulation.batch; "
            "import sys; sys.exit(0 if dict(os.environ) == before else 1)")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    assert subprocess.run([sys.executable, "-c", code], env=env, timeout=300).returncode == 0


# ---- a real core environment -------------------------------------------------------------------

CORE_ONLY = ("viser", "cmaes", "distributed", "dask", "pyarrow", "tqdm", "trimesh")


def _requirements(dist: str, extras: frozenset = frozenset()) -> list[tuple[str, frozenset]]:
    from packaging.requirements import Requirement

    out = []
    for text in metadata.requires(dist) or []:
        r = Requirement(text)
        env_ok = r.marker is None or any(r.marker.evaluate({"extra": e}) for e in (extras or {""}))
        if env_ok:
            out.append((r.name, frozenset(r.extras)))
    return out


def core_closure() -> list[metadata.Distribution]:
    """The distributions `pip install quadsim` (no extras) brings, from the installed metadata."""
    seen, todo, dists = set(), list(_requirements("quadsim")), []
    while todo:
        name, extras = todo.pop()
        key = name.lower().replace("_", "-")
        if key in seen:
            continue
        seen.add(key)
        d = metadata.distribution(name)
        dists.append(d)
        todo.extend(_requirements(name, extras))
    return dists


@pytest.fixture(scope="module")
def core_env(tmp_path_factory):
    """(python of a fresh venv with only the core closure, its environment)."""
    tmp = tmp_path_factory.mktemp("core")
    site = tmp / "site"
    site.mkdir()
    for d in core_closure():
        root = Path(d.locate_file(""))
        tops = {Path(str(f)).parts[0] for f in d.files or []}
        for top in tops:
            src = root / top
            if top in ("..", "bin") or not src.exists() or (site / top).exists():
                continue
            (site / top).symlink_to(src)
    (site / "quadsim_app").symlink_to(REPO / "app")  # the app's package as an install names it (package-dir)
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "_core.pth").write_text(f"{site}\n{REPO}\n", encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    return py, env, tmp


def _run(core_env, *args, cwd=None):
    py, env, tmp = core_env
    return subprocess.run([str(py), *args], capture_output=True, text=True, timeout=600, env=env, cwd=cwd or tmp)


@pytest.mark.slow
def test_core_environment_has_no_extras(core_env):
    names = {d.metadata["Name"].lower() for d in core_closure()}
    assert {"numpy", "scipy", "control", "numba"} <= names
    assert not names & set(CORE_ONLY), names & set(CORE_ONLY)
    p = _run(core_env, "-c", "import importlib.util as u, sys, quadsim; "
             f"print([m for m in {CORE_ONLY!r} if u.find_spec(m)]); print(quadsim.__file__)")
    assert p.returncode == 0, p.stderr
    missing, where = p.stdout.split("\n")[:2]
    assert missing == "[]" and Path(where).is_relative_to(REPO)


@pytest.mark.slow
def test_core_install_flies_run_and_montecarlo(core_env):
    p = _run(core_env, "-m", "quadsim", "run", "--controller", "pd", "--trajectory", "diamond",
             "--start", "0,0,0", "--stop", "1,0,0", "--json")
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    assert d["iterations"] == 180 and d["status"] == "reached_goal"
    p = _run(core_env, "-m", "quadsim", "montecarlo", "--runs", "8", "--disturbance", "indoor", "--seed", "1",
             "--json")
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout)["runs"] == 8
    p = _run(core_env, "-m", "quadsim", "analyze", "--controller", "pd", "--json")
    assert p.returncode == 0, p.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.parametrize("argv,extra", [
    (["-m", "quadsim", "sweep", "--vary", "pd.kp_pos[0]=2:20:2", "--out", "r.parquet"], "sweep"),
    (["-m", "quadsim", "sweep", "--vary", "pd.kp_pos[0]=2:20:2", "--workers", "2", "--out", "r.csv"], "sweep"),
    (["-m", "quadsim", "montecarlo", "--runs", "4", "--disturbance", "indoor", "--workers", "2"], "sweep"),
    (["-m", "quadsim", "tune", "--controller", "pd", "--budget", "4"], "tune"),
    (["-m", "quadsim_app", "--port", "0"], "app"),
], ids=["sweep-parquet", "sweep-workers", "montecarlo-workers", "tune", "app"])
def test_a_missing_extra_is_named_in_one_line(core_env, argv, extra):
    p = _run(core_env, *argv)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pip install 'quadsim[{extra}]'" in lines[0], p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.slow
def test_core_sweep_in_process_to_csv_needs_no_extra(core_env):
    _, _, tmp = core_env
    p = _run(core_env, "-m", "quadsim", "sweep", "--vary", "pd.kp_pos[0]=4:8:2", "--out", "rows.csv")
    assert p.returncode == 0, p.stderr[-2000:]
    rows = (tmp / "rows.csv").read_text().strip().splitlines()
    assert len(rows) == 3  # header and two runs


def test_the_all_extra_is_every_other_extra():
    import tomllib

    extras = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    union = set().union(*(set(v) for k, v in extras.items() if k not in ("all", "test", "docs")))
    assert set(extras["all"]) == union
    assert set(extras["docs"]) <= set(extras["test"])  # the suite builds the docs


def test_the_lock_pins_every_package_but_quadsim():
    lines = [ln for ln in (REPO / "requirements" / "lock.txt").read_text().splitlines() if ln and ln[0] != "#"]
    assert lines and all("==" in ln and " @ " not in ln for ln in lines), [ln for ln in lines if "==" not in ln]
    names = {ln.split("==")[0].lower() for ln in lines}
    assert "quadsim" not in names and {"numpy", "scipy", "control", "numba", "viser", "pytest"} <= names
