"""Process-wide settings that only entry points make (the CLI, the app, benchmarks, the tests):
importing quadsim changes nothing of the process."""

from __future__ import annotations


def limit_blas_threads(n: int = 1) -> None:
    """Run BLAS/LAPACK on n threads from now on (threadpoolctl; effective after numpy was loaded).

    quadsim's linear algebra is small (12-state LQR designs, 4x4 allocations): thread start-up
    dominates it, and a threaded OpenBLAS competes with the compiled kernel's own threads for the
    cores. Measured on a 2-core machine: an LQR design 2.4 ms single-threaded vs 3.0 ms threaded."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n, user_api="blas")  # applied now; kept until the process ends
