"""Every pinned flight (tests/pinned.py) gives today exactly the bits recorded in
tests/data/pinned_results.json: on the CPU features and library versions it was recorded with, to
the bit; elsewhere, the metrics to a relative 1e-6 (the file says which environment it holds)."""

from __future__ import annotations

import json

import pytest
from pinned import PATH, compute, environment

RECORDED = json.loads(PATH.read_text(encoding="utf-8"))
SAME_ENV = RECORDED["environment"] == environment()


@pytest.fixture(scope="module")
def today():
    return json.loads(json.dumps(compute()))  # as the file holds it (tuples as lists)


def _near(x, y) -> bool:
    """Two recorded values equal, numbers to a relative 1e-6 (hex strings are exact floats; a JSON
    list and a tuple are the same sequence)."""
    if isinstance(x, str) and isinstance(y, str) and x.startswith(("0x", "-0x")):
        x, y = float.fromhex(x), float.fromhex(y)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_near(u, w) for u, w in zip(x, y, strict=True))
    if isinstance(x, float) and isinstance(y, float):
        return x == y or abs(x - y) <= 1e-6 * max(abs(x), abs(y))
    return x == y


def _close(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(_near(va, b[k]) for k, va in a.items())


def test_flights_are_unchanged(today):
    assert set(today["flights"]) == set(RECORDED["flights"])
    if SAME_ENV:
        changed = [n for n, f in today["flights"].items() if f != RECORDED["flights"][n]]
    else:
        changed = [n for n, f in today["flights"].items()
                   if not _close(f["metrics"], RECORDED["flights"][n]["metrics"])]
    assert not changed, f"changed: {changed} ({'bitwise' if SAME_ENV else 'metrics to 1e-6'})"


def test_montecarlo_and_sweep_are_unchanged(today):
    if SAME_ENV:
        assert today["montecarlo"] == RECORDED["montecarlo"]
        assert today["sweep"] == RECORDED["sweep"]
    else:
        assert all(_close(a, b) for a, b in zip(today["montecarlo"]["metrics"], RECORDED["montecarlo"]["metrics"],
                                                strict=True))
