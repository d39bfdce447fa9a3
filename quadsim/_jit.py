"""The one switch between compiled (numba, cached) and plain-Python execution of the kernel.

Set QUADSIM_NO_JIT=1 before importing quadsim to run every kernel function as ordinary Python
(same source, no second copy of the physics). numba is imported lazily and only when compiling.
"""

from __future__ import annotations

import os

JIT_ENABLED = os.environ.get("QUADSIM_NO_JIT", "").strip().lower() in ("", "0", "false", "no")


def jit(fn=None, *, parallel: bool = False, inline: bool = False):
    """numba.njit(cache=True, nogil=True) when JIT_ENABLED, else the function itself.
    inline=True inlines the function into its compiled callers (numba IR inlining: small hot
    functions, whose array arguments would otherwise cost a wide call)."""

    def wrap(f):
        if not JIT_ENABLED:
            return f
        import numba

        return numba.njit(cache=True, nogil=True, parallel=parallel, error_model="numpy",
                          inline="always" if inline else "never")(f)

    return wrap if fn is None else wrap(fn)


if JIT_ENABLED:
    from numba import prange  # noqa: F401  (numba recognises this object inside compiled code)
else:
    prange = range
