"""Draw quadsim's layers (docs/img/layers.png) from the code's own imports.

    python scripts/draw_layers.py [OUT.png]

One band per layer of tests/test_architecture.py's LAYERS, the bottom layer at the bottom; in
each band a box per module, its width by its lines of code. Every import points down a band or
stays inside its package (tests/test_architecture.py checks it); the app sits on top of all."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from importgraph import graph, modules  # noqa: E402
from test_architecture import LAYERS  # noqa: E402

NOTES = {
    "quadsim.kernel": "all the numba code: the loop, dynamics, laws, layout",
    "quadsim.runtime": "process settings, numerics fingerprint",
    "quadsim.model": "records: vehicle, gains, trajectories, world",
    "quadsim.simulation": "simulate, batch, metrics, reference",
    "quadsim.analysis": "linear analysis at hover",
    "quadsim.files": "TOML, JSON, CSV, figures, firmware",
    "quadsim.studies": "Monte-Carlo, compare, tune, sweep",
    "quadsim.cli": "the quadsim command",
    "quadsim_app": "the browser app (viser)",
    "quadsim": "the package's face: Scenario, simulate, montecarlo, ...",
    "quadsim.__main__": "python -m quadsim",
    "quadsim._version": "the one version",
    "quadsim.extras": "what needs which extra",
}


def members(pkg: str, mods: dict) -> list[str]:
    """The modules of a layer's entry (the bare `quadsim` is its face, __init__.py, alone)."""
    return [m for m in mods if m == pkg or (pkg != "quadsim" and m.startswith(pkg + "."))]


def lines_of(pkg: str, mods: dict) -> int:
    return sum(len(mods[m].read_text(encoding="utf-8").splitlines()) for m in members(pkg, mods))


def main(out: str) -> None:
    mods = modules()
    edges = graph()
    layers = [*LAYERS, ("quadsim_app",)]
    fig, ax = plt.subplots(figsize=(11, 0.85 * len(layers) + 0.6), dpi=110)
    ax.set_xlim(0, 100)
    ax.set_ylim(0, len(layers))
    ax.axis("off")
    for row, layer in enumerate(layers):
        sizes = [max(lines_of(pkg, mods), 1) for pkg in layer]
        x = 1.0
        for pkg, size in zip(layer, sizes, strict=True):
            w = 98.0 / len(layer)
            color = "#f3d9b1" if pkg == "quadsim_app" else "#c9dcf0" if pkg != "quadsim.kernel" else "#d8ecd0"
            ax.add_patch(FancyBboxPatch((x, row + 0.12), w - 1.0, 0.76, boxstyle="round,pad=0.0,rounding_size=0.08",
                                        facecolor=color, edgecolor="#56708c"))
            n_mods = len(members(pkg, mods))
            ax.text(x + 0.8, row + 0.62, pkg, fontsize=10, weight="bold", va="center")
            ax.text(x + 0.8, row + 0.32, f"{NOTES.get(pkg, '')}  ({n_mods} module{'s' * (n_mods != 1)}, "
                    f"{size} lines)", fontsize=7.5, va="center", color="#333")
            x += w
    n_edges = sum(len(t) for t in edges.values())
    ax.set_title(f"quadsim's layers, bottom up: each imports only its own package and those below it "
                 f"({n_edges} imports, no cycle)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(REPO / "docs" / "img" / "layers.png"))
