# SPDX-License-Identifier: GPL-3.0-or-later
"""Optional dependencies: what only one door needs is an extra of the package, imported when used.

``pip install fairspline`` gives the numeric core, the scan and io layers and every door; pictures
(``--png``, ``demo``, ``scripts/reproduce_paper``) need the ``render`` extra (pyvista, matplotlib), the
``to_trimesh()`` conversion the ``trimesh`` extra, and the progress bars on a terminal the ``progress``
extra (tqdm; without it the commands run without a bar).  :func:`require` turns a missing one into an
error that names the extra to install.
"""

from __future__ import annotations

import importlib

from .errors import FairsplineError

__all__ = ["EXTRAS", "MissingExtraError", "require"]

#: extra -> the modules it installs (setup.cfg's [options.extras_require] lists the same)
EXTRAS = {"render": ("pyvista", "matplotlib"), "trimesh": ("trimesh",), "progress": ("tqdm",)}


class MissingExtraError(FairsplineError, ImportError):
    """An optional dependency is not installed.  A FairsplineError (so the doors report it in one line
    and the CLI exits 2) and an ImportError (so ``except ImportError`` catches it too)."""


def require(module, extra, what):
    """Import ``module`` and return it, or raise :class:`MissingExtraError` naming ``extra``.

    Parameters
    ----------
    module : str
        The module to import (e.g. ``"pyvista"``).
    extra : str
        The package extra that installs it, a key of :data:`EXTRAS`.
    what : str
        What needs it, for the message (e.g. ``"--png"``).

    Returns
    -------
    module
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(
            f"{what} needs {module}, which is not installed; install the {extra} extra: pip install fairspline[{extra}]"
        ) from None
