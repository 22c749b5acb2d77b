"""One compiled-kernel cache for the whole test session and every process it starts.

The numba kernels of a Lagrangian take seconds to compile, the Lagrangian-independent
libraries (``solver/derivation/libraries/``) more: compiled once into this session's
temporary directory, they are loaded from it by the test process itself
(``solver.derivation.kernels.set_default_cache_dir``) and by its subprocesses
(``ARMOPT_CACHE_DIR`` for the CLI, ``cache_dir`` of the service tests' settings). Tests of the
cache itself pass
their own directory. Set here at import, before the other conftest files read it.

Under pytest-xdist (``make test`` runs ``-n 2``) the controller makes the directory and its
workers inherit it through ``_ARMOPT_TEST_KERNELS``, so each kernel is compiled once for the
whole run. Sharing is safe: a kernel file is written to a temporary name and renamed into
place (content-addressed, verified on load), and numba's own cache files are written the same
way. The controller removes the directory when the run ends.

Tests are marked by where they live: ``service`` (tests/service, real database and broker),
``browser`` (tests/web, headless Chromium, every one of them also ``slow``); ``slow`` marks
the long ones, so that ``pytest -m "not slow"`` (``make test-fast``) is the quick loop.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from solver.derivation.kernels import set_default_cache_dir

_SHARED = "_ARMOPT_TEST_KERNELS"
_OWNER = _SHARED not in os.environ
KERNEL_CACHE = os.environ.setdefault(_SHARED, tempfile.mkdtemp(prefix="armopt-test-kernels-"))
os.environ["ARMOPT_CACHE_DIR"] = KERNEL_CACHE
set_default_cache_dir(KERNEL_CACHE)

#: The marker each test folder gives its tests.
_FOLDER_MARKS = {"service": "service", "web": "browser"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    tests = Path(__file__).parent
    for item in items:
        parts = Path(str(item.path)).relative_to(tests.parent).parts
        if parts[0] == "tests" and len(parts) > 2 and parts[1] in _FOLDER_MARKS:
            item.add_marker(_FOLDER_MARKS[parts[1]])
            if parts[1] == "web":
                item.add_marker("slow")


def pytest_unconfigure(config: pytest.Config) -> None:
    if _OWNER and not hasattr(config, "workerinput"):
        shutil.rmtree(KERNEL_CACHE, ignore_errors=True)
