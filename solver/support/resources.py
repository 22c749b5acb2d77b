"""Data directories shipped with the package: found in an installed wheel or a checkout.

The wheel maps the repository's ``examples/`` to ``solver/examples/``, ``web/`` to
``service/web/`` and ``migrations/`` to ``service/migrations/`` (pyproject.toml,
``[tool.setuptools.package-dir]``), so the directories are not moved in the source tree.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["data_dir", "EXAMPLES_DIR", "SOLVER_DIR"]


def data_dir(package: Path, name: str) -> Path:
    """The data directory ``name`` of the top-level package whose directory is ``package``.

    ``<package>/<name>`` in an installed wheel, else ``<checkout>/<name>`` next to the
    package's directory (a source checkout or an editable install).
    """
    installed = package / name
    return installed if installed.is_dir() else package.parent / name


#: The directory of the ``solver`` package.
SOLVER_DIR = Path(__file__).resolve().parents[1]
#: The paper's cases (``examples/*.json``), for ``armopt reproduce`` and the dashboard.
EXAMPLES_DIR = data_dir(SOLVER_DIR, "examples")
