"""The code base passes ruff (configured in pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    folders = ["quadsim", "app", "tests", "benchmarks", "assets", "scripts", "examples"]
    p = subprocess.run([sys.executable, "-m", "ruff", "check", *folders],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
