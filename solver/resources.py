"""Data directories shipped with the package: found in an installed wheel or a checkout.

The wheel maps the repository's ``examples/`` to ``solver/examples/``, ``web/`` to
``service/web/`` and ``migrations/`` to ``service/migrations/`` (pyproject.toml,
``[tool.setuptools.package-dir]``), so the directories are not moved in the source tree.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["data_dir", "EXAMPLES_DIR"]


def data_dir(package_file: str, name: str) -> Path:
    """The data directory ``name`` of the package whose ``__file__`` is ``package_file``.

    ``<package>/<name>`` in an installed wheel, else ``<checkout>/<name>`` next to the
    package's directory (a source checkout or an editable install).
    """
    here = Path(package_file).resolve().parent
    installed = here / name
    return installed if installed.is_dir() else here.parent / name


#: The paper's cases (``examples/*.json``), for ``armopt reproduce`` and the dashboard.
EXAMPLES_DIR = data_dir(__file__, "examples")
