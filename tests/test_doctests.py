"""The examples in quadsim's docstrings run and print what they say (doctest), module by module:
every module of quadsim but the numba kernel, so that examples added later run too."""

from __future__ import annotations

import doctest
import functools
import importlib
import inspect
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _module_names() -> list[str]:
    names = []
    for path in sorted((REPO / "quadsim").rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if parts[:2] == ["quadsim", "kernel"]:
            continue  # compiled by numba: no examples there
        names.append(".".join(parts))
    return names


MODULES = _module_names()

# The public API whose docstrings carry numpydoc sections and examples.
DOCUMENTED = {
    "quadsim": ["__doc__"],
    "quadsim.model.scenario": ["Scenario"],
    "quadsim.simulation.simulate": ["Result", "simulate"],
    "quadsim.simulation.batch": ["simulate_batch"],
    "quadsim.simulation.reference": ["simulate_reference"],
    "quadsim.simulation.metrics": ["Metrics"],
    "quadsim.studies.montecarlo": ["montecarlo", "MonteCarloResult"],
    "quadsim.studies.compare": ["compare", "scenarios"],
    "quadsim.studies.tune": ["tune", "TuneResult"],
    "quadsim.studies.sweep": ["sweep", "parse_vary", "LocalBackend", "DaskBackend"],
    "quadsim.studies.report": ["reproduce_table"],
    "quadsim.files.figures": ["save_report_figures"],
    "quadsim.model.vehicle": ["Vehicle", "Vehicle.with_errors", "Vehicle.hover_thrust_N",
                              "Vehicle.rotor_thrust_limits_N", "crazyflie"],
    "quadsim.model.config": ["SimConfig"],
    "quadsim.model.disturbance": ["Disturbance", "Disturbance.preset", "Disturbance.with_", "Gust", "Turbulence"],
    "quadsim.model.controllers": ["PDGains", "LQRGains", "LQRGains.preset", "LQRGains.design", "SE3Gains",
                                  "default_gains"],
    "quadsim.model.trajectories": ["CircleHelix", "DiamondHelix", "FigureEight", "MinimumSnap", "Hover", "Step",
                                   "make_trajectory", "Trajectory.evaluate"],
    "quadsim.analysis": ["analyze", "Analysis", "margins_under_errors", "margins", "loop_margins"],
    "quadsim.files.formats": ["gains_to_toml", "gains_from_toml", "gains_file_from_toml", "save_gains", "load_gains",
                              "load_gains_file", "scenario_from_dict", "save_scenario", "load_scenario", "write_csv",
                              "FileErrors"],
    "quadsim.model.controllers.registry": ["ControllerSpec", "register", "spec_of"],
    "quadsim.model.registry": ["Registry"],
    "quadsim.model.fields": ["declare", "describe", "parse_value"],
    "quadsim.cli.main": ["main"],
}


def _run(name: str) -> tuple[doctest.TestResults, str]:
    module = importlib.import_module(name)
    out: list[str] = []
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in doctest.DocTestFinder().find(module, name):
        runner.run(test, out=out.append)
    return doctest.TestResults(runner.failures, runner.tries), "".join(out)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    results, report = _run(name)
    assert results.failed == 0, report


@pytest.mark.parametrize("name", sorted(DOCUMENTED))
def test_the_public_api_has_numpydoc_examples(name):
    module = importlib.import_module(name)
    for attr in DOCUMENTED[name]:
        obj = module if attr == "__doc__" else functools.reduce(getattr, attr.split("."), module)
        doc = inspect.getdoc(obj) or ""
        assert "\nExamples\n--------\n" in doc and ">>> " in doc, f"{name}.{attr}: no Examples section"
        if attr != "__doc__" and (inspect.isfunction(obj) or inspect.isclass(obj)):
            params = [p for p in inspect.signature(obj).parameters if p != "self"]
            if params:
                assert "\nParameters\n----------\n" in doc or "\nAttributes\n----------\n" in doc, \
                    f"{name}.{attr}: no Parameters section"
        if inspect.isfunction(obj):
            assert "\nReturns\n-------\n" in doc, f"{name}.{attr}: no Returns section"
