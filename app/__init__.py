"""quadsim's browser tuning app (viser): a thin layer over the headless `quadsim` package.

`quadsim-app [--host 127.0.0.1] [--port 8080] [--exports DIR]` (or `python -m app`)."""

import os

# Small LQR designs (12 states) are faster on single-threaded OpenBLAS: thread start-up dominates
# (docs/architecture.md §4.4). Only effective when set before numpy is first imported, which is the
# case for the console script and `python -m app`.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
