"""The project's exception and warning: every error a user can cause is a FairsplineError."""


class FairsplineError(ValueError):
    """Bad input or parameters. The message says what is wrong, where, and what to do."""


class FairsplineWarning(UserWarning):
    """Something in the input was repaired (e.g. repeated points dropped)."""
