"""Process-wide settings that only entry points make (the CLI, the app, benchmarks, the tests):
importing quadsim changes nothing of the process. And what decides the last bits of the numbers a
process computes: `numerics_fingerprint`."""

from __future__ import annotations


def limit_blas_threads(n: int = 1) -> None:
    """Run BLAS/LAPACK on n threads from now on (threadpoolctl; effective after numpy was loaded).

    quadsim's linear algebra is small (12-state LQR designs, 4x4 allocations): thread start-up
    dominates it, and a threaded OpenBLAS competes with the compiled kernel's own threads for the
    cores. Measured on a 2-core machine: an LQR design 2.4 ms single-threaded vs 3.0 ms threaded."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n, user_api="blas")  # applied now; kept until the process ends


def _cpu_info() -> tuple[str, str]:
    """(model name, the floating-point-relevant flags) of this CPU, from /proc/cpuinfo (Linux);
    elsewhere platform.processor() and no flags."""
    import platform
    from pathlib import Path

    model, flags = "", ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and not model:
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                wanted = ("avx", "avx2", "fma", "avx512f", "sse4_2")
                flags = " ".join(f for f in value.split() if f in wanted)
    except OSError:
        pass
    return model or platform.processor(), flags


def numerics_fingerprint() -> dict[str, str]:
    """What decides the last bits of quadsim's numbers on this machine, as strings.

    Two processes with equal fingerprints compute every result bit for bit alike; with different
    ones, results agree only to their round-off. The keys:

    - ``machine``, ``cpu_model``, ``cpu_flags``: the CPU (``cpu_flags``: of avx, avx2, fma,
      avx512f, sse4_2, those it has);
    - ``kernel_target``: the CPU numba compiles the kernel for (``NUMBA_CPU_NAME`` and
      ``NUMBA_CPU_FEATURES`` when set, else the host's: LLVM's name for it), which decides FMA and
      vector instructions in the compiled loop;
    - ``blas``: every BLAS library loaded by numpy and scipy, with its version and the kernel family
      (core type) it runs, as threadpoolctl reports them (OpenBLAS picks the family at run time
      from the CPU, or from ``OPENBLAS_CORETYPE``); LAPACK's last bits (a Riccati solve, a
      least-squares fit) follow it;
    - ``python``, ``numpy``, ``scipy``, ``numba``, ``llvmlite``, ``control``: the versions.

    Loads numpy, scipy.linalg (their BLAS libraries) and numba (seconds on a first import)."""
    import platform
    import sys
    from importlib.metadata import version

    import numpy  # noqa: F401 - loads numpy's BLAS, so that threadpoolctl sees it
    import scipy.linalg  # noqa: F401 - and scipy's
    from threadpoolctl import threadpool_info

    from quadsim.kernel.jit import compile_target

    model, flags = _cpu_info()
    target = compile_target()
    blas = sorted({f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')} ({i.get('prefix')})"
                   for i in threadpool_info() if i.get("user_api") == "blas"})
    return {"machine": platform.machine(), "cpu_model": model, "cpu_flags": flags, "kernel_target": target,
            "blas": "; ".join(blas), "python": sys.version.split()[0],
            **{name: version(name) for name in ("numpy", "scipy", "numba", "llvmlite", "control")}}
