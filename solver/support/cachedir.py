"""Where the per-user cache of derivations and numba kernels lives.

The one place of the solver that reads the environment: ``ARMOPT_CACHE_DIR`` moves the
cache (empty: none), as it does for the service's workers (``service.core.config``), and
the platform's conventions (``XDG_CACHE_HOME`` on Linux, ``LOCALAPPDATA`` on Windows) place
it by default. :mod:`solver.derivation.kernels` reads it once per call that names no cache
directory; the trust rules (owner-only directory, verified files) are applied there.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["platform_cache_dir", "user_cache_dir"]


def platform_cache_dir() -> str:
    """This user's cache directory of armopt on this platform: ``$XDG_CACHE_HOME/armopt``
    (an absolute ``XDG_CACHE_HOME``), else ``~/.cache/armopt``; ``~/Library/Caches/armopt``
    on macOS, ``%LOCALAPPDATA%\\armopt\\Cache`` on Windows."""
    if sys.platform == "win32":
        local = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return os.path.join(local, "armopt", "Cache")
    if sys.platform == "darwin":
        return str(Path.home() / "Library" / "Caches" / "armopt")
    base = os.environ.get("XDG_CACHE_HOME", "")
    return os.path.join(base if os.path.isabs(base) else str(Path.home() / ".cache"), "armopt")


def user_cache_dir() -> str | None:
    """The per-user kernel cache: ``ARMOPT_CACHE_DIR`` if set (empty: none), else
    :func:`platform_cache_dir`."""
    moved = os.environ.get("ARMOPT_CACHE_DIR")
    if moved is not None:
        return moved or None
    return platform_cache_dir()
