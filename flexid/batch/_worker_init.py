"""Process-pool worker initializer. Imports nothing numerical on purpose: the BLAS thread
limits must be in the environment before numpy is first imported in the worker."""

import os

_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
         "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def pin_blas_threads(n: int = 1) -> None:
    """Set every BLAS/OpenMP thread-count variable to ``n`` (called in each worker)."""
    for v in _VARS:
        os.environ[v] = str(n)


def blas_env(n: int = 1) -> dict:
    return {v: str(n) for v in _VARS}
