"""The public API passes mypy (configured in pyproject.toml: quadsim but its numba kernel, with
a strict part for the simulation, studies and figures)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_clean(request, tmp_path):
    # mypy's cache under pytest's (ignored by git; a warm run takes a second), else a fresh one
    pytest_cache = getattr(request.config, "cache", None)  # None under -p no:cacheprovider
    cache = pytest_cache.mkdir("mypy") if pytest_cache is not None else tmp_path / "mypy"
    p = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(cache)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
