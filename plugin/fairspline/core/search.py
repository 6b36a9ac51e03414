"""The search for the least number of segments meeting a tolerance (paper §2, "Controlling the
approximation error": a bisection followed by steps)."""

from __future__ import annotations

from .errors import FairsplineError

__all__ = ["tolerance_test", "least_segments"]


class Unresolved:
    """A fit the segments could not make (plain least squares is ill-posed as the segments approach the
    data's count): it meets no tolerance, and says why."""

    rms_error = float("inf")

    def __init__(self, error):
        self.error = error


def tolerance_test(fit, tol):
    """``meets(L)``: whether ``fit(L).rms_error <= tol``; each fit is made once and kept in ``meets.fits``.
    A fit that raises :class:`FairsplineError` (a singular system) is kept as :class:`Unresolved`."""
    fits = {}

    def meets(L):
        if L not in fits:
            try:
                fits[L] = fit(L)
            except FairsplineError as e:
                fits[L] = Unresolved(e)
        return fits[L].rms_error <= tol

    meets.fits = fits
    return meets


def least_segments(meets, lo, hi, start=None):
    """Least L in [lo, hi] with ``meets(L)`` true and ``meets(L - 1)`` false (or L = lo); None if hi fails.

    As in the paper's search: bracket the answer between a violating and a meeting L, bisect (which
    assumes the error falls as L grows), then step down while L - 1 still meets, so the result holds
    even where it does not.  The bracket is found by doubling up from ``lo`` (so the costly large fits
    are made only when needed) or, given a ``start`` known to meet, by doubling steps down from it.
    """
    if start is None:
        bad, good = lo - 1, lo
        while not meets(good):
            if good >= hi:
                return None
            bad, good = good, min(hi, 2 * good)
    else:
        good, step = start, 1
        while True:
            k = good - step
            if k < lo:
                bad = lo - 1
                break
            if not meets(k):
                bad = k
                break
            good, step = k, 2 * step
    while good - bad > 1:
        mid = (good + bad) // 2
        if meets(mid):
            good = mid
        else:
            bad = mid
    while good - 1 >= lo and meets(good - 1):
        good -= 1
    return good
