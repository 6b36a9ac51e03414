r"""Fair interpolation with additional control points (ACP): the paper's own baseline (its Table 3, Fig. 4b).

The paper compares its ADP scheme with one that, after Halstead et al., inserts enough knots that the
interpolation constraints decouple, and takes the control points of the finer spline as the degrees
of freedom of the same energy (eq. 1).  Here every data interval gets two more knots, i.e. three
polynomial segments, so m points give :math:`L = 3(m - 1)` segments (:math:`3m` closed): the paper's
L = 354 for its 119-point profile.

Knots.  The energy is evaluated on uniform knots of unit spacing, where the paper's stiffness matrices
(eq. 4) are exact; with three unit segments per data interval the data sit at every third knot,
:math:`t_i = 3i`.  That is what the paper can mean: its eq. (4) holds only on uniform knots, and it
says that any other knots would need the energy integrated numerically, which it avoids.  The
parameterization (chord, centripetal) therefore plays no part here: the data are spaced uniformly
by index, as in fair interpolation without ADP.  (Read the other way, data at unit spacing and knots
at their thirds, the parameter s = t/3 turns eq. (1) into :math:`3\alpha E_1 + 27\beta E_2` on the
unit knots: the same scheme with beta/alpha nine times larger, ``alpha=1, beta=9`` here.)

The problem.  With :math:`K = \alpha K_1 + \beta K_2` assembled over all L segments (eq. 5) and
:math:`B_K` the collocation rows of the data parameters,

.. math:: \min_V V^T K V \quad \text{subject to} \quad B_K V = P,

every control point free and the end conditions with them.  Its KKT system

.. math:: \begin{bmatrix} K & B_K^T \\ B_K & 0 \end{bmatrix}
          \begin{bmatrix} V \\ \Lambda \end{bmatrix} = \begin{bmatrix} 0 \\ P \end{bmatrix}

is banded once its unknowns are sorted along the curve, and :class:`~fairspline.core.solvers.AxisSolver`
factors it by a band LU in time and memory linear in m.  It is the very system that solver builds for
fair interpolation with ADP when every interval receives two inserted points (known points at every
third of N = 3(m - 1) + 1 unit-spaced parameters): ACP on the paper's knots is ADP inserted everywhere,
and what ADP saves is the unknowns where the data need none.
"""

from __future__ import annotations

import numpy as np

from .errors import FairsplineError

__all__ = ["DOFS", "SUBDIVISION", "acp_layout", "check_dof"]

#: the degrees of freedom of fair interpolation: additional data points (the paper's scheme) or
#: additional control points (its baseline)
DOFS = ("adp", "acp")

#: polynomial segments per data interval: the data parameters and two more knots in each interval
SUBDIVISION = 3


def acp_layout(m, closed=False):
    """Where the m data points sit on ACP's unit knots, and how many unit-spaced parameters there are.

    Open: data at :math:`0, 3, \\dots, 3(m - 1)`, N = 3(m - 1) + 1 parameters, L = N - 1 segments.
    Closed: data at :math:`0, 3, \\dots, 3(m - 1)` of N = 3m periodic parameters, L = 3m segments.

    Parameters
    ----------
    m : int
        Number of data points.
    closed : bool
        A periodic curve (the last interval joins the last point to the first).

    Returns
    -------
    pos : (m,) intp ndarray
        The data points' parameters.
    n : int
        Number of unit-spaced parameters N.
    """
    m = int(m)
    pos = SUBDIVISION * np.arange(m, dtype=np.intp)
    return pos, (SUBDIVISION * m if closed else SUBDIVISION * (m - 1) + 1)


def check_dof(dof):
    """The degrees of freedom named by ``dof``, checked.

    Parameters
    ----------
    dof : str
        ``"adp"`` or ``"acp"``, in any case.

    Returns
    -------
    str
        ``"adp"`` or ``"acp"``.

    Raises
    ------
    FairsplineError
        For anything else, naming both choices.
    """
    if isinstance(dof, str) and dof.strip().lower() in DOFS:
        return dof.strip().lower()
    raise FairsplineError(
        f"dof={dof!r}: choose 'adp' (additional data points, inserted where data is lacking: the paper's "
        f"scheme) or 'acp' (additional control points: three segments per data interval, its baseline)"
    )
