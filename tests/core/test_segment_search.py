"""The least-segments search with the errors it has seen (core/search.py, ``least_segments(error=)``): the same
answer as the plain bisection where the error falls with L, checked against a scan of every L, in no more
tests on a smooth error (a least-squares RMS: a power of L over a noise floor), and the documented property
(L meets, L - 1 does not) where the error does not fall monotonically."""

import numpy as np
import pytest

from fairspline.core.search import least_segments


def _counted(err, tol):
    seen = {}

    def meets(L):
        if L not in seen:
            seen[L] = err(L)
        return seen[L] <= tol

    return meets, seen


def _falling(seed):
    """Both searches on one falling error: (truth, plain answer, guided answer, plain tests, guided tests)."""
    rng = np.random.default_rng(seed)
    power, scale, floor = rng.uniform(0.5, 3.0), rng.uniform(5.0, 500.0), rng.uniform(0.0, 0.5)
    hi = int(rng.integers(20, 600))
    tol = rng.uniform(floor + 0.05, 2.0)
    err = lambda L: floor + scale * float(L) ** -power  # noqa: E731
    truth = next((L for L in range(1, hi + 1) if err(L) <= tol), None)
    plain, seen_plain = _counted(err, tol)
    guided, seen_guided = _counted(err, tol)
    a = least_segments(plain, 1, hi)
    b = least_segments(guided, 1, hi, error=lambda L: seen_guided[L] / tol)
    return truth, a, b, len(seen_plain), len(seen_guided)


@pytest.mark.parametrize("seed", range(40))
def test_same_answer_as_bisection_on_falling_errors_in_no_more_tests(seed):
    truth, a, b, n_plain, n_guided = _falling(seed)
    assert a == truth and b == truth
    assert n_guided <= n_plain


def test_fewer_tests_overall_on_falling_errors():
    runs = [_falling(seed) for seed in range(40)]
    assert sum(r[4] for r in runs) <= 0.9 * sum(r[3] for r in runs)  # 318 against 386 when written


@pytest.mark.parametrize("seed", range(20))
def test_the_result_holds_where_the_error_wanders(seed):
    rng = np.random.default_rng(100 + seed)
    hi = int(rng.integers(10, 300))
    wobble = rng.uniform(0.7, 1.3, hi + 1)
    err = lambda L: 50.0 * float(L) ** -1.2 * wobble[L]  # noqa: E731
    tol = float(np.median([err(L) for L in range(1, hi + 1)]))
    meets, seen = _counted(err, tol)
    L = least_segments(meets, 1, hi, error=lambda L: seen[L] / tol)
    assert L is not None and err(L) <= tol and (L == 1 or err(L - 1) > tol)


def test_none_when_even_the_most_segments_fail():
    meets, seen = _counted(lambda L: 10.0 / L, 0.01)
    assert least_segments(meets, 1, 64, error=lambda L: seen[L] / 0.01) is None
