"""The project's exception and warning: every error a user can cause is a FairsplineError; a missing
optional dependency is a :class:`MissingExtraError` that names the extra to install."""

import importlib


class FairsplineError(ValueError):
    """Bad input or parameters. The message says what is wrong, where, and what to do."""


class FairsplineWarning(UserWarning):
    """Something in the input was repaired (e.g. repeated points dropped)."""


def one_line(e):
    """An exception as the one line a door shows: its message with the whitespace collapsed, and the
    exception's type in front unless it is a :class:`FairsplineError` (whose message says it all).

    Parameters
    ----------
    e : BaseException

    Returns
    -------
    str
    """
    text = " ".join(str(e).split())
    if isinstance(e, FairsplineError):
        return text or type(e).__name__
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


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
        The package extra that installs it, a key of :data:`fairspline.app.extras.EXTRAS`.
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
