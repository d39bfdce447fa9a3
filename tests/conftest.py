import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # LQR designs: ~1 ms single-threaded
