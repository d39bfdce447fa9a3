"""The shape of the code, checked from its own imports (tests/importgraph.py reads every import,
at module level and inside functions)."""

from __future__ import annotations

import ast

from importgraph import REPO, cycles, graph, modules


def test_no_import_cycles_in_quadsim_and_app():
    assert cycles(graph()) == []


def _in_quadsim(mod: str) -> bool:
    return mod == "quadsim" or mod.startswith("quadsim.")


def test_quadsim_never_imports_the_app_or_viser():
    for mod, targets in graph().items():
        if _in_quadsim(mod):
            assert not [t for t in targets if t.startswith("quadsim_app")], mod
    for mod, path in modules().items():
        if _in_quadsim(mod):
            text = path.read_text(encoding="utf-8")
            assert "import viser" not in text and "from viser" not in text, mod


def test_numba_only_in_the_kernel_package():
    users = []
    for mod, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "numba" or n.startswith("numba.") for n in names):
                users.append(mod)
    assert users and all(m.startswith("quadsim.kernel") for m in users), sorted(set(users))
    assert (REPO / "quadsim" / "kernel" / "layout.py").exists()


# quadsim's packages from the bottom up; a module may import its own package and those below it
# (docs/internals.md §0). The kernel reads nothing of quadsim but itself (test_simulate checks
# that at the level of names too).
LAYERS = (
    ("quadsim._version", "quadsim.extras"),
    ("quadsim.kernel",),
    ("quadsim.runtime",),  # process settings and the numerics fingerprint (which asks the kernel its target)
    ("quadsim.model",),
    ("quadsim.simulation",),
    ("quadsim.analysis", "quadsim.files"),
    ("quadsim.studies", "quadsim.firmware"),  # firmware: its own controllers, built from a checkout
    ("quadsim.cli",),
    ("quadsim.__main__", "quadsim"),
)


def _layer(mod: str) -> tuple[int, str]:
    for i, layer in enumerate(LAYERS):
        for pkg in layer:
            if mod == pkg or (pkg != "quadsim" and mod.startswith(pkg + ".")):
                return i, pkg
    raise AssertionError(f"{mod}: in no layer of LAYERS")


def test_quadsim_imports_point_down_its_layers():
    upward = []
    for mod, targets in graph().items():
        if not _in_quadsim(mod):
            continue
        (lm, pm) = _layer(mod)
        for t in targets:
            lt, pt = _layer(t)
            if lt > lm or (lt == lm and pt != pm and lm < len(LAYERS) - 1):
                upward.append(f"{mod} -> {t}")
    assert upward == []
