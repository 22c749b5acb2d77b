"""BLAS threads of a solve: one, as the service's workers run (threadpoolctl).

The solver's linear algebra is many small products and factorizations (matrices of tens of
rows): a second BLAS thread only adds synchronization, and on a busy two-core machine made
a warm solve about five times slower (bench/README.md). :func:`solver.pipeline.solve_spec`,
:func:`solver.method.hybrid.solve` and the fits run inside :func:`one_blas_thread`; the
process's own limits are restored when they return.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

__all__ = ["one_blas_thread"]

#: The threadpoolctl controller, made on first use (after scipy's BLAS is loaded).
_CONTROLLER: list[Any] = []


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit the BLAS libraries loaded in this process (OpenBLAS, MKL, BLIS) to one thread
    inside the block (nested blocks cost 0.05 ms each)."""
    if not _CONTROLLER:
        import scipy.linalg  # noqa: F401  (loads scipy's BLAS before the controller looks)
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    with _CONTROLLER[0].limit(limits=1, user_api="blas"):
        yield
