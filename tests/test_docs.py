"""The documentation cannot rot: the site builds with warnings as errors (the examples run inside
the build), every public name is in the API reference, every code block of the README and the docs
pages runs (or says why not), every example runs and says what it must, and every table of
measured numbers names the command and the date that measured it."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from docblocks import PAGES, REPO, blocks, commands

BIN = Path(sys.executable).parent  # the environment's console scripts: quadsim, mkdocs
RUN = {"python", "bash", "sh", "console", "toml", "json"}  # code; text, yaml and plain fences are output or pictures
PUBLIC = ("quadsim", "quadsim.analysis", "quadsim.files", "quadsim.files.figures", "quadsim.model.controllers",
          "quadsim.simulation.batch", "quadsim.studies.montecarlo", "quadsim.studies.sweep", "quadsim.studies.tune",
          "quadsim.firmware")


def _env() -> dict:
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _build_site(out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "mkdocs"), "build", "--strict", "--site-dir", str(out)], cwd=REPO, env=dict(
        _env(), NO_MKDOCS_2_WARNING="1"), capture_output=True, text=True, timeout=900)


def _run_block(block, cwd: Path) -> subprocess.CompletedProcess:
    """Run a python or shell block in the folder cwd (examples/ linked into it)."""
    (cwd / "examples").symlink_to(REPO / "examples")
    if block.lang == "python":
        argv = [sys.executable, "-c", block.code]
    else:
        lines = commands(block.code)
        assert lines, block.where
        argv = ["bash", "-euo", "pipefail", "-c", "\n".join(lines)]
    return subprocess.run(argv, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """The site's build and every runnable block, two at a time (the machine's two cores: each is a
    process of its own, independent of the others), started once for the module."""
    pool = ThreadPoolExecutor(max_workers=2)
    out = tmp_path_factory.mktemp("site")
    site_job = pool.submit(_build_site, out)
    runs = {b.where: pool.submit(_run_block, b, tmp_path_factory.mktemp("block")) for b in _blocks()
            if b.not_run is None and b.lang not in ("toml", "json")}
    yield out, site_job, runs
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.fixture(scope="module")
def site(jobs):
    out, site_job, _ = jobs
    p = site_job.result()
    assert p.returncode == 0, p.stderr[-4000:]
    return out


def test_the_site_builds_strict_with_every_page_and_the_examples_output(site):
    for page in ("getting-started", "tuning", "vehicles-and-worlds", "analysis", "files", "cli", "architecture",
                 "examples", "api/quadsim"):
        assert (site / page / "index.html").exists(), page
    examples = (site / "examples" / "index.html").read_text(encoding="utf-8")
    assert examples.count("from the build of these pages") == 4 and "montecarlo_wind.png" in examples
    assert (site / "examples" / "montecarlo_wind.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _inventory(site: Path) -> set[str]:
    data = (site / "objects.inv").read_bytes()
    body = zlib.decompress(data.split(b"\n", 4)[4]).decode()
    return {line.split(" ", 1)[0] for line in body.splitlines()}


def test_every_public_name_is_in_the_api_reference(site):
    import importlib

    names = _inventory(site)
    missing = [f"{mod}.{n}" for mod in PUBLIC for n in importlib.import_module(mod).__all__
               if f"{mod}.{n}" not in names]
    assert not missing, missing


def _blocks():
    return [b for b in blocks() if b.lang in RUN]


@pytest.mark.parametrize("block", _blocks(), ids=lambda b: b.where)
def test_every_code_block_runs_or_says_why_not(block, jobs):
    if block.not_run is not None:
        assert len(block.not_run) > 10, f"{block.where}: give the reason a block is not run"
        pytest.skip(f"marked not run: {block.not_run}")
    if block.lang == "toml":
        doc = tomllib.loads(block.code)
        if "controller" in doc:  # a gains file: the one reader of gains files takes it
            from quadsim import files

            files.gains_from_toml(block.code)
        return
    if block.lang == "json":
        json.loads(block.code)
        return
    p = jobs[2][block.where].result()
    assert p.returncode == 0, f"{block.where}\n{p.stdout[-1500:]}\n{p.stderr[-3000:]}"


def test_a_not_run_marker_stands_on_a_block():
    marks = sum(len(re.findall(r"^<!-- not run: .+ -->$", p.read_text(encoding="utf-8"), re.M)) for p in PAGES)
    assert marks == sum(1 for b in blocks() if b.not_run is not None)


LABEL = re.compile(r"measured|made by|made with|from the build|source|prints|python |quadsim |\.ci/run", re.I)


def test_every_table_of_numbers_names_what_measured_it():
    """A table with numbers in it has, in the lines just above it (its caption), the command that
    made it and, for measurements, the date: "Measured on 2026-12-25 by `...`", "made by `...`",
    or a parameter table's "source"."""
    bad = []
    for path in PAGES:
        lines = path.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            if not line.startswith("|") or (i and lines[i - 1].startswith("|")):
                continue
            table = []
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                table.append(lines[j])
                j += 1
            if not any(re.search(r"\d", row) for row in table[2:]):
                continue
            caption = "\n".join(lines[max(0, i - 12):i])
            if not LABEL.search(caption):
                bad.append(f"{path.relative_to(REPO)}:{i + 1}")
    assert not bad, bad


EXAMPLES = sorted((REPO / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_every_example_runs_and_says_what_it_must(script, site):
    """Every example is shown in the docs, so the build ran it (a failing one fails the build); what it
    printed and wrote is kept in the site's _examples/ (scripts/docs_hooks.py)."""
    folder = site / "_examples" / script.name
    assert (folder / "stdout.txt").exists(), f"{script.name} is shown on no page (<!-- example: {script.name} -->)"
    out = (folder / "stdout.txt").read_text(encoding="utf-8")
    if script.name == "report_table.py":
        # the PD rows fly the report's setup: its iterations and times, our MSE (kernel-only numbers)
        assert ("| pd (report) | diamond | (0, 0, 0) → (1, 0, 0) | 180 it, 9 s, 0.012 | 180, 9.00 s, reached_goal "
                "| 0.0126 |") in out
        assert ("| pd (report) | circle | (0, 0, 0) → (1, 0, 0) | 600 it, 30 s, 0.027 | 600, 30.00 s, timeout "
                "| 0.0280 |") in out
    elif script.name == "tune_pd_robustly.py":
        assert out.startswith("improved:") and "feasible" in out.splitlines()[0]
        means = [float(m) for m in re.findall(r"mean MSE ([0-9.]+) m²", out)]
        assert len(means) == 2 and means[1] < means[0]  # the tuned gains beat the report's on fresh runs
    elif script.name == "montecarlo_wind.py":
        assert out.startswith("400 runs:") and (folder / "montecarlo_wind.png").stat().st_size > 10_000
    elif script.name == "firmware_params.py":
        import yaml

        doc = yaml.safe_load((folder / "mellinger_cf2x_L250.yaml").read_text(encoding="utf-8"))
        params = doc["robot_types"]["cf2x_L250"]["firmware_params"]
        assert params["stabilizer"]["controller"] == 2 and len(params["ctrlMel"]) == 19
        assert "reached_goal" in out.splitlines()[0]
    elif script.name == "firmware_pid.py":
        lines = out.splitlines()
        assert lines[0].startswith("hover needs 427") and "thrust_base is 36000" in lines[0]
        sink = float(re.search(r"sinks ([0-9.]+) cm", lines[1]).group(1))
        assert 5.0 < sink < 15.0  # thrust_base below the hover need: the integral catches up (docs/firmware.md)
        rms = [float(m) for m in re.findall(r"RMS error ([0-9.]+) cm", out)]
        assert len(rms) == 2 and rms[0] > 5 * rms[1]  # no velocity feed-forward: the PID lags the circle
    else:
        raise AssertionError(f"{script.name}: a new example needs its expectations here")
