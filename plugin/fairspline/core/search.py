"""The search for the least number of segments meeting a tolerance (paper §2, "Controlling the
approximation error": a bisection followed by steps)."""

from __future__ import annotations

import math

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


def least_segments(meets, lo, hi, start=None, error=None):
    r"""Least L in [lo, hi] with ``meets(L)`` true and ``meets(L - 1)`` false (or L = lo); None if hi fails.

    As in the paper's search: bracket the answer between a violating and a meeting L, bisect (which
    assumes the error falls as L grows), then step down while L - 1 still meets, so the result holds
    even where it does not.  The bracket is found by doubling up from ``lo`` (so the costly large fits
    are made only when needed; given ``error``, in smaller steps near the tolerance, see below) or, given a
    ``start`` known to meet, by doubling steps down from it.

    ``error(L)``, optional: the fit's error over the tolerance (> 1 violates), for an L already tried.  The
    bracket is then narrowed where :math:`\log` error, linear in :math:`\log L` between the bracket's
    ends, crosses 0 (rounded up to an integer, kept inside the bracket), and by bisection where that end
    moved twice running (the interpolation's slow side): the same answer where the error falls with L, in
    fewer fits where it falls smoothly (a least-squares fit's RMS, roughly a power of L).
    """
    if start is None:
        bad, good = lo - 1, lo
        while not meets(good):
            if good >= hi:
                return None
            step = min(hi, 2 * good)
            if error is not None and bad >= max(lo, 1):
                # the power of L through the last two errors meets the tolerance before 2 L: a step to 1.1 times
                # there (at least a quarter up), so the costliest fit of the doubling is not made far above it
                e1, e2 = error(bad), error(good)
                if 1.0 < e2 < e1 < math.inf:
                    slope = math.log(e2 / e1) / math.log(good / bad)
                    # in logs: an error that barely falls puts the crossing beyond any float
                    log_cross = math.log(good) - math.log(e2) / slope
                    if log_cross < math.log(step):
                        step = min(step, max(math.ceil(1.1 * math.exp(log_cross)), good + max(1, good // 4)))
            bad, good = good, step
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
    moved = []  # which end each probe moved
    while good - bad > 1:
        mid = (good + bad) // 2
        if error is not None and bad >= max(lo, 1) and moved[-2:] not in (["bad", "bad"], ["good", "good"]):
            eb, eg = error(bad), error(good)
            if 1.0 < eb < math.inf and 0.0 < eg <= 1.0:
                xb, xg = math.log(bad), math.log(good)
                x = xb + math.log(eb) * (xg - xb) / (math.log(eb) - math.log(eg))
                mid = min(max(math.ceil(math.exp(x) - 1e-9), bad + 1), good - 1)
        if meets(mid):
            good = mid
            moved.append("good")
        else:
            bad = mid
            moved.append("bad")
    while good - 1 >= lo and meets(good - 1):
        good -= 1
    return good
