"""The kernel: every piece of quadsim that numba compiles, and its data layout.

    layout     the slots of the arrays the loop reads and writes, and its records (plain Python)
    jit        the switch between numba (cached on disk) and plain Python (QUADSIM_NO_JIT=1)
    rotation   quaternions and Z-X-Y Euler angles · rng: PCG32 streams, ziggurat normals
    dynamics   rigid body, rotors and mixer, drag, RK4 · laws, se3_law: the control laws
    loop       the simulation loop (one run, a parallel batch)

Importing this package, or `layout`, loads no numba: the records of the model pack themselves with
the layout's constants, and the compiled modules load on the first simulation (`load()`). The
compile cache is keyed on the sources of this package alone (`jit.cache_dir`): an edit anywhere
else in quadsim reuses the compiled kernel, an edit here compiles it again.
"""

from __future__ import annotations

import importlib


def load():
    """The compiled loop module `quadsim.kernel.loop` (numba is imported, and the kernel loaded from
    its cache or compiled, on the first call)."""
    return importlib.import_module("quadsim.kernel.loop")
