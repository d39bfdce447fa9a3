"""The one switch between compiled (numba, cached) and plain-Python execution of the kernel.

Set QUADSIM_NO_JIT=1 before importing quadsim to run every kernel function as ordinary Python
(same source, no second copy of the physics); numba is then never imported.

The compiled code is cached in `<cache root>/numba-<digest of the kernel package's sources>` (cache
root: $NUMBA_CACHE_DIR if set, else $XDG_CACHE_HOME/quadsim or ~/.cache/quadsim). numba alone keys
its cache on the timestamp of the file that holds the jitted function, so an edit of an inlined
callee in another file would silently keep running the stale kernel; keying the directory on
every source file of this package makes any kernel edit a recompile, and nothing outside it
(compiled code reads only this package: its functions and the layout's constants) does.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import types
from pathlib import Path

JIT_ENABLED = os.environ.get("QUADSIM_NO_JIT", "").strip().lower() in ("", "0", "false", "no")


KERNEL_DIR = Path(__file__).resolve().parent  # the quadsim.kernel package


def source_digest(package_dir: Path = KERNEL_DIR) -> str:
    """16 hex digits of a SHA-256 over the names and contents of every .py file below package_dir."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


@functools.cache
def cache_dir() -> str:
    """Where numba caches quadsim's compiled functions (see the module docstring)."""
    root = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "quadsim")
    return os.path.join(root, f"numba-{source_digest()}")


def jit(fn=None, *, parallel: bool = False, inline: bool = False):
    """numba.njit(cache=True, nogil=True) when JIT_ENABLED, else the function itself.
    inline=True inlines the function into its compiled callers (numba IR inlining: small hot
    functions, whose array arguments would otherwise cost a wide call)."""

    def wrap(f):
        if not JIT_ENABLED:
            return f
        import numba

        # numba fixes a function's cache path when it is decorated: point it at our directory for
        # this decoration only, leaving the process-wide setting to whoever else uses numba
        previous = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = cache_dir()
        try:
            return numba.njit(cache=True, nogil=True, parallel=parallel, error_model="numpy",
                              inline="always" if inline else "never")(f)
        finally:
            numba.config.CACHE_DIR = previous

    return wrap if fn is None else wrap(fn)


def specialise(template, name: str, *, parallel: bool = False, **constants):
    """A compiled variant of the function `template` in which the module globals named in
    `constants` take the given values: compile-time constants to numba, which prunes the branches
    they decide before typing, so a variant's compiled code holds only the paths it takes. One
    source: the variant runs template's own code object (plain Python with QUADSIM_NO_JIT=1).
    Its qualified name `<template>__<name>` gives each variant its own entry in numba's disk
    cache; a variant compiles, or loads from the cache, on its first call."""
    scope = dict(template.__globals__)
    unknown = sorted(set(constants) - set(scope))
    if unknown:
        raise ValueError(f"constants: {unknown} are not globals of {template.__qualname__}")
    scope.update(constants)
    fn = types.FunctionType(template.__code__, scope, template.__name__, template.__defaults__,
                            template.__closure__)
    fn.__qualname__ = f"{template.__qualname__}__{name}"
    fn.__doc__, fn.__module__ = template.__doc__, template.__module__
    return jit(fn, parallel=parallel)


def compile_target() -> str:
    """The CPU numba compiles the kernel for: $NUMBA_CPU_NAME (and $NUMBA_CPU_FEATURES) when set,
    else the host's, by LLVM's name for it ('skylake-avx512', 'znver4', 'generic', ...). It decides
    whether the compiled loop fuses multiplies and adds (FMA), hence the last bits of its results.
    'plain Python' when the JIT is off."""
    if not JIT_ENABLED:
        return "plain Python"
    import llvmlite.binding as llvm
    import numba

    target = numba.config.CPU_NAME or llvm.get_host_cpu_name()
    if numba.config.CPU_FEATURES:
        target += f" [{numba.config.CPU_FEATURES}]"
    return target


@contextlib.contextmanager
def worker_threads(n: int | None):
    """Run the parallel kernel on n worker threads inside the block (None or 0: all of numba's, one
    per core; more than numba's NUMBA_NUM_THREADS runs that many)."""
    if not JIT_ENABLED:
        yield
        return
    import numba

    prev = numba.get_num_threads()
    numba.set_num_threads(max(1, min(n or numba.config.NUMBA_NUM_THREADS, numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(prev)


def __getattr__(name: str):
    """`prange`: numba's parallel range when compiling (numba recognises that object inside
    compiled code), else `range`; looked up on first use, so importing this module loads no numba."""
    if name == "prange":
        if not JIT_ENABLED:
            return range
        from numba import prange

        return prange
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
