"""Optional parts of quadsim and the pip extra that brings each.

The core (`pip install quadsim`: numpy, scipy, python-control, numba, matplotlib, threadpoolctl)
simulates, runs Monte-Carlo studies in process, analyses, compares and draws figures; what needs
more names its extra when the module is missing:

=====  ==========================  =====================================================
extra  packages                    needed for
=====  ==========================  =====================================================
tune   cmaes, tqdm                 CMA-ES auto-tuning (`quadsim tune`; --method random not)
sweep  dask[distributed], pyarrow  dask clusters (`--workers`, `--scheduler`), Parquet
app    viser                       the browser app (`quadsim-app`)
mesh   trimesh                     regenerating the quadrotor meshes (assets/)
all    every extra above
=====  ==========================  =====================================================
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message names the pip extra to install."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import and return `module`, or raise MissingExtra naming `extra` (`what` needs it)."""
    if not available(module):
        raise MissingExtra(f"{what} needs {module.split('.')[0]}, which is not installed: "
                           f"pip install 'quadsim[{extra}]'")
    return importlib.import_module(module)


def available(module: str) -> bool:
    """True when `module` can be imported."""
    try:  # find_spec of a submodule raises when its parent package is missing
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False
