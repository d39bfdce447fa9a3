"""A non-editable install: the wheel built from this checkout, installed into a fresh virtual
environment outside the checkout, serves the real quadrotor meshes from any working directory.

The wheel is installed with --no-deps; its dependencies (numpy, viser, ...) come from the test
environment through a .pth line, which adds that site-packages folder to sys.path without running
its .pth files, so the editable install of this checkout stays invisible to the fresh environment
(checked: `quadsim_app` and `quadsim` import from the fresh environment)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import pytest
from headless import REPO, HeadlessClient, start_app_process

pytestmark = pytest.mark.slow


def run(argv, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(argv, capture_output=True, text=True, timeout=300, **kw)
    assert p.returncode == 0, f"{argv}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}"
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(fresh venv folder, its environment for subprocesses, the wheel)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy of what the package is built from: the build leaves no build/ in the checkout
    for name in ("quadsim", "app", "assets"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, src / name)
    dist = tmp / "dist"
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist), str(src)],
        cwd=tmp)
    (wheel,) = dist.glob("quadsim-*.whl")
    venv = tmp / "venv"
    run([sys.executable, "-m", "venv", str(venv)])
    py = venv / "bin" / "python"
    run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--disable-pip-version-check", str(wheel)])
    site = run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site, "_quadsim_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n", encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env["NUMBA_CACHE_DIR"] = str(tmp / "numba-cache")  # never touch the suite's kernel cache
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return venv, env, wheel


def test_wheel_carries_the_meshes(installed):
    _, _, wheel = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("quadrotor_body.glb", "propeller.glb", "propeller_mirrored.glb", "propeller_front.glb",
              "quadrotor_layout.json"):
        assert f"quadsim_app/assets/{f}" in names, sorted(n for n in names if "assets" in n)


def test_installed_app_serves_the_real_mesh_from_another_folder(installed, tmp_path):
    venv, env, _ = installed
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = run([str(venv / "bin" / "python"), "-c", "import quadsim_app, quadsim, quadsim_app.scene as s; "
                 "print(quadsim_app.__file__); print(quadsim.__file__); print(s.assets_dir())"], cwd=elsewhere, env=env)
    for line in where.stdout.split():
        assert Path(line).resolve().is_relative_to(venv.resolve()), where.stdout  # not this checkout

    log = tmp_path / "app.log"
    proc, url, _ = start_app_process(tmp_path / "exports", command=[str(venv / "bin" / "quadsim-app")],
                                     cwd=elsewhere, env=env, log_path=log, timeout_s=120)
    try:
        client = HeadlessClient(int(url.rsplit(":", 1)[1]), record=True)
        try:
            deadline = time.monotonic() + 60
            while "/quad/body" not in client.glbs or len(client.glbs) < 5:
                assert time.monotonic() < deadline, f"no meshes served: {sorted(client.glbs)}"
                time.sleep(0.05)
            assets = REPO / "assets"
            assert client.glbs["/quad/body"] == (assets / "quadrotor_body.glb").read_bytes()
            assert client.glbs["/quad/rotor_1/prop"] == (assets / "propeller_front.glb").read_bytes()
            assert client.glbs["/quad/rotor_2/prop"] == (assets / "propeller.glb").read_bytes()
            assert client.glbs["/quad/rotor_3/prop"] == (assets / "propeller_mirrored.glb").read_bytes()
        finally:
            client.close()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
    text = log.read_text(encoding="utf-8", errors="replace")
    assert "stand-in" not in text and "Traceback" not in text, text[-2000:]


def test_scripts_use_the_active_environment():
    """scripts/_env.sh inside an active venv: that venv's python, and no pip run while its install
    stamp is current (the suite itself was installed by scripts/test into this environment)."""
    stamps = list(Path(sys.prefix).glob(".quadsim-install-*"))
    if not stamps:
        pytest.skip("this environment was not set up by scripts/test or scripts/app")
    env = {k: v for k, v in os.environ.items() if k not in ("CONDA_PREFIX", "CONDA_DEFAULT_ENV")}
    env["VIRTUAL_ENV"] = sys.prefix
    p = run(["bash", "-c", '. scripts/_env.sh && quadsim_env all,test && echo "PY=$PY"'], cwd=REPO, env=env)
    assert p.stdout.strip().splitlines()[-1] == f"PY={sys.prefix}/bin/python"
    assert "installing" not in p.stderr and "creating" not in p.stderr, p.stderr
