"""The project's exception and warning: every error a user can cause is a FairsplineError."""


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
