"""One compiled-kernel cache for the whole test session and every process it starts.

The numba kernels of a Lagrangian take seconds to compile, the Lagrangian-independent
libraries (``solver.derivation.libraries.canonical``, ``solver.derivation.libraries.taylor``) more: compiled once into this session's
temporary directory, they are loaded from it by the test process itself
(``solver.derivation.kernels.set_default_cache_dir``) and by its subprocesses (``ARMOPT_CACHE_DIR``
for the CLI, ``cache_dir`` of the service tests' settings). Tests of the cache itself pass
their own directory. Set here at import, before the other conftest files read it.
"""

from __future__ import annotations

import os
import shutil
import tempfile

from solver.derivation.kernels import set_default_cache_dir

KERNEL_CACHE = tempfile.mkdtemp(prefix="armopt-test-kernels-")  # mode 0700
os.environ["ARMOPT_CACHE_DIR"] = KERNEL_CACHE
set_default_cache_dir(KERNEL_CACHE)


def pytest_unconfigure() -> None:
    shutil.rmtree(KERNEL_CACHE, ignore_errors=True)
