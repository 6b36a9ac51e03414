"""Independent dense reference implementations, written straight from the paper.

T. I. Vassilev, "A Method for Fair B-spline Interpolation and Approximation by Insertion of
Additional Data Points" (paper/vassilev-fair-bspline-adp.txt), with the conventions of DESIGN.md
("Conventions that make our numbers the paper's numbers").

Nothing here imports or copies the library: the basis is built symbolically from the
truncated-power formula of the cardinal B-spline, matrices are dense numpy, the linear systems are
eq. (6)-(11) (interpolation), eq. (13)-(15) (approximation), eq. (18)-(24) (surfaces) taken
literally, and the masked-surface reference is a dense KKT solve.  Slow but obvious.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import sympy as sp

TABLE1 = np.array([[0.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], [0.0, 0.5, 6.5, 7.6, 6.5, 1.2, 0.62, 0.6, 0.6]]).T
TABLE2 = np.array(
    [[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], [0.0, 0.1, 0.2, 0.4, 1.0, 6.6, 7.2, 7.4, 7.5, 7.6]]
).T

# eq. (4), literally
K1S_PAPER = np.array([[6, 7, -12, -1], [7, 34, -29, -12], [-12, -29, 34, 7], [-1, -12, 7, 6]]) / 120.0
K2S_PAPER = np.array([[2, -3, 0, 1], [-3, 6, -3, 0], [0, -3, 6, -3], [1, 0, -3, 2]]) / 6.0

X_SYM = sp.Symbol("x", real=True)


# --------------------------------------------------------------------------------------------
# Cardinal B-spline, symbolically (truncated-power formula)
# --------------------------------------------------------------------------------------------
@lru_cache(maxsize=None)
def cardinal_pieces(p: int):
    """Polynomial pieces of the cardinal B-spline N_p with knots 0, 1, ..., p+1.

    N_p(x) = 1/p! * sum_{k=0}^{p+1} (-1)^k C(p+1, k) (x - k)_+^p ; on [q, q+1] only k <= q count.
    Returns a list of p+1 sympy polynomials in X_SYM, piece q valid on [q, q+1].
    """
    x = X_SYM
    pieces = []
    for q in range(p + 1):
        expr = sum(sp.Integer(-1) ** k * sp.binomial(p + 1, k) * (x - k) ** p for k in range(q + 1))
        pieces.append(sp.expand(expr / sp.factorial(p)))
    return pieces


@lru_cache(maxsize=None)
def segment_basis(p: int):
    """The p+1 basis functions alive on the unit segment [0, 1] as polynomials in local u.

    With unit knots, control point j of a degree-p curve has B_j(t) = N_p(t - j + p); on segment s
    the live ones are j = s..s+p, and B_{s+i}(s + u) = N_p(u + p - i), i.e. piece p - i of N_p.
    """
    u = X_SYM
    return [sp.expand(cardinal_pieces(p)[p - i].subs(X_SYM, u + p - i)) for i in range(p + 1)]


@lru_cache(maxsize=None)
def local_stiffness_exact(p: int, d: int):
    """Exact rational matrix  int_0^1 B^(d) B^(d)T du  (sympy Matrix)."""
    u = X_SYM
    b = [sp.Poly(sp.diff(f, u, d), u, domain="QQ") for f in segment_basis(p)]

    def integral01(i, j):  # exact: antiderivative of the product at 1 and 0
        prim = (b[i] * b[j]).integrate()
        return prim.eval(1) - prim.eval(0)

    return sp.Matrix(p + 1, p + 1, integral01)


def local_stiffness(p: int, d: int) -> np.ndarray:
    return np.array(local_stiffness_exact(p, d).tolist(), dtype=float)


def assemble(L: int, p: int, d: int) -> np.ndarray:
    """Dense global matrix: sum over the L unit segments of the local one (eq. 5)."""
    ks = local_stiffness(p, d)
    K = np.zeros((L + p, L + p))
    for s in range(L):
        K[s : s + p + 1, s : s + p + 1] += ks
    return K


def energy_matrix(L: int, p: int, alpha: float, beta: float) -> np.ndarray:
    """K = alpha K1 + beta K2 (eq. 3, 5)."""
    return alpha * assemble(L, p, 1) + beta * assemble(L, p, 2)


# --------------------------------------------------------------------------------------------
# Numeric evaluation from the symbolic pieces
# --------------------------------------------------------------------------------------------
@lru_cache(maxsize=None)
def _piece_coeffs(p: int, d: int):
    """numpy polyval coefficient arrays for each piece of N_p^(d)."""
    out = []
    for f in cardinal_pieces(p):
        g = sp.Poly(sp.diff(f, X_SYM, d), X_SYM)
        c = [float(v) for v in g.all_coeffs()] if not g.is_zero else [0.0]
        out.append(np.array(c))
    return out


def cardinal(x, p: int, d: int = 0) -> np.ndarray:
    """N_p^(d)(x) evaluated numerically (0 outside [0, p+1]; right-continuous pieces)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    coeffs = _piece_coeffs(p, d)
    q = np.floor(x).astype(int)  # right-continuous; x >= p+1 is outside the support
    for k in range(p + 1):
        sel = q == k
        if np.any(sel):
            out[sel] = np.polyval(coeffs[k], x[sel])
    return out


def collocation(t, L: int, p: int, d: int = 0) -> np.ndarray:
    """Dense (len(t), L+p) matrix of B_j^(d)(t_i), B_j(t) = N_p(t - j + p)."""
    t = np.asarray(t, dtype=float)
    M = np.zeros((t.size, L + p))
    for j in range(L + p):
        M[:, j] = cardinal(t - j + p, p, d)
    # points at the very right end t == L: use the left limit (pieces are polynomials, take the
    # segment L-1 representation) so that derivatives of order p are well-defined there too
    at_end = np.isclose(t, L, rtol=0, atol=1e-13)
    if np.any(at_end):
        for j in range(L + p):
            xe = L - j + p
            if 0 < xe <= p + 1:
                M[at_end, j] = np.polyval(_piece_coeffs(p, d)[int(math.ceil(xe)) - 1], xe)
            else:
                M[at_end, j] = 0.0
    return M


def evaluate(V, t, p: int, d: int = 0) -> np.ndarray:
    V = np.asarray(V, dtype=float)
    L = V.shape[0] - p
    return collocation(t, L, p, d) @ V


# --------------------------------------------------------------------------------------------
# ADP rule (paper: "Parameterization and choice of the additional data points"; DESIGN.md 2)
# --------------------------------------------------------------------------------------------
def chord_lengths(points, parameterization="chord") -> np.ndarray:
    P = np.asarray(points, dtype=float)
    d = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if parameterization == "chord":
        return d
    if parameterization == "centripetal":
        return np.sqrt(d)
    if parameterization == "uniform":
        return np.ones_like(d)
    raise ValueError(parameterization)


def adp_counts(points, parameterization="chord") -> np.ndarray:
    """n_i = max(1, floor(du_i/du + 1/2)) sub-intervals per interval (n_i - 1 inserted points)."""
    du_i = chord_lengths(points, parameterization)
    du = du_i.sum() / du_i.size  # u_n / (n - 1): total over number of intervals
    return np.maximum(1, np.floor(du_i / du + 0.5)).astype(int)


def layout(n_sub) -> tuple[np.ndarray, np.ndarray]:
    """Integer index of each measured point and of each inserted point, given n_i per interval."""
    known, inserted = [0], []
    k = 0
    for n in n_sub:
        inserted.extend(range(k + 1, k + n))
        k += n
        known.append(k)
    return np.array(known), np.array(inserted, dtype=int)


# --------------------------------------------------------------------------------------------
# Fair interpolation, eq. (6)-(11)
# --------------------------------------------------------------------------------------------
def end_rows(N: int, p: int, kind="paper", rng=None) -> tuple[np.ndarray, np.ndarray]:
    """Rows of A for the p-1 end conditions: (start rows, end rows) over the N+p-1 controls.

    kind="paper" with p == 3 is eq. (7) literally: 1/6 [4 1 0 ...] and 1/6 [... 0 1 4].
    For other degrees, or kind="random", any nonsingular completion will do (the end conditions
    are free unknowns, so the curve does not depend on the choice).
    """
    n_ctrl = N + p - 1
    s = (p - 1) // 2
    e = p - 1 - s
    S = np.zeros((s, n_ctrl))
    E = np.zeros((e, n_ctrl))
    if kind == "paper" and p == 3:
        S[0, :2] = [4 / 6, 1 / 6]
        E[0, -2:] = [1 / 6, 4 / 6]
        return S, E
    if kind == "random":
        rng = np.random.default_rng(rng)
        return rng.normal(size=S.shape), rng.normal(size=E.shape)
    # derivative rows at the two ends (Hermite-type, nonsingular)
    L = N - 1
    for i in range(s):
        S[i] = collocation([0.0], L, p, i + 1)[0]
    for i in range(e):
        E[i] = collocation([float(L)], L, p, i + 1)[0]
    return S, E


def interp_system(N: int, p: int, kind="paper", rng=None):
    """A (square, N+p-1) and the row index in P of each of the N points, eq. (6)-(7)."""
    L = N - 1
    S, E = end_rows(N, p, kind, rng)
    Bc = collocation(np.arange(N, dtype=float), L, p)
    A = np.vstack([S, Bc, E])
    point_rows = np.arange(S.shape[0], S.shape[0] + N)
    end_idx = np.r_[np.arange(S.shape[0]), np.arange(S.shape[0] + N, A.shape[0])]
    return A, point_rows, end_idx


def fair_interpolate_known(Pk, known, N, *, alpha=1.0, beta=1.0, p=3, kind="paper", rng=None, X_override=None):
    """Dense eq. (9)-(11): data Pk at integer indices `known` among 0..N-1, the rest unknown.

    Returns (V, X, A, P).  X_override: use these unknown values instead of the optimum (to build
    "another interpolant" for the minimality property).
    """
    Pk = np.asarray(Pk, dtype=float)
    dim = Pk.shape[1]
    L = N - 1
    A, point_rows, end_idx = interp_system(N, p, kind, rng)
    n = A.shape[0]
    known_rows = point_rows[np.asarray(known, dtype=int)]
    unknown_rows = np.setdiff1d(np.arange(n), known_rows)
    D = np.zeros((n, unknown_rows.size))
    D[unknown_rows, np.arange(unknown_rows.size)] = 1.0
    D0 = np.zeros((n, dim))
    D0[known_rows] = Pk
    Ainv = np.linalg.inv(A)
    K = energy_matrix(L, p, alpha, beta)
    KA = Ainv.T @ K @ Ainv
    if X_override is None:
        X = np.linalg.solve(D.T @ KA @ D, -D.T @ KA @ D0)  # eq. (11)
    else:
        X = np.asarray(X_override, dtype=float)
    P = D @ X + D0  # eq. (8)
    V = Ainv @ P  # eq. (9)
    return V, X, A, P


def fair_interpolate_curve(points, *, alpha=1.0, beta=1.0, parameterization="chord", adp=True, p=3, kind="paper"):
    """Whole pipeline: ADP layout then eq. (9)-(11). Returns dict with V, params, inserted, energy."""
    P = np.asarray(points, dtype=float)
    m = P.shape[0]
    n_sub = adp_counts(P, parameterization) if adp else np.ones(m - 1, dtype=int)
    known, inserted = layout(n_sub)
    N = m + inserted.size
    V, X, A, _ = fair_interpolate_known(P, known, N, alpha=alpha, beta=beta, p=p, kind=kind)
    K = energy_matrix(N - 1, p, alpha, beta)
    return dict(
        V=V,
        params=known.astype(float),
        inserted=inserted.astype(float),
        L=N - 1,
        n_sub=n_sub,
        energy=float(np.einsum("id,ij,jd->", V, K, V)),
    )


# --------------------------------------------------------------------------------------------
# Fair approximation, eq. (13)-(15)
# --------------------------------------------------------------------------------------------
def fair_approximate_known(Pk, known, N, L, *, alpha=1.0, beta=1.0, p=3, X_override=None):
    """N points (known ones given) at t_k = k L/(N-1); A = B^T B, RHS B^T P with unknown P rows."""
    Pk = np.asarray(Pk, dtype=float)
    known = np.asarray(known, dtype=int)
    unknown = np.setdiff1d(np.arange(N), known)
    t = np.arange(N) * (L / (N - 1))
    B = collocation(t, L, p)
    A = B.T @ B  # eq. (13): <B_i, B_j>, unit weights
    D = B.T[:, unknown]  # eq. (14)
    D0 = B.T[:, known] @ Pk
    Ainv = np.linalg.inv(A)
    K = energy_matrix(L, p, alpha, beta)
    KA = Ainv.T @ K @ Ainv
    if X_override is None:
        if unknown.size:
            X = np.linalg.solve(D.T @ KA @ D, -D.T @ KA @ D0)
        else:
            X = np.zeros((0, Pk.shape[1]))
    else:
        X = np.asarray(X_override, dtype=float)
    V = Ainv @ (D @ X + D0)
    return V, X, t


def approx_condition(points, L, *, alpha=1.0, beta=1.0, parameterization="chord", p=3):
    """max(cond A, cond D^T K_A D): A = B^T B (eq. 13) and the eq. (11) matrix of the approximation."""
    P = np.asarray(points, dtype=float)
    known, inserted = layout(adp_counts(P, parameterization))
    N = P.shape[0] + inserted.size
    t = np.arange(N) * (L / (N - 1))
    B = collocation(t, L, p)
    cA = float(np.linalg.cond(B.T @ B))
    if inserted.size == 0:
        return cA
    Ainv = np.linalg.inv(B.T @ B)
    KA = Ainv.T @ energy_matrix(L, p, alpha, beta) @ Ainv
    D = B.T[:, inserted]
    return max(cA, float(np.linalg.cond(D.T @ KA @ D)))


def fair_approximate_curve(points, L, *, alpha=1.0, beta=1.0, parameterization="chord", adp=True, p=3):
    P = np.asarray(points, dtype=float)
    m = P.shape[0]
    n_sub = adp_counts(P, parameterization) if adp else np.ones(m - 1, dtype=int)
    known, inserted = layout(n_sub)
    N = m + inserted.size
    V, X, t = fair_approximate_known(P, known, N, L, alpha=alpha, beta=beta, p=p)
    W = evaluate(V, t[known], p)
    EA = np.sum((P - W) ** 2) / (m - 1)  # eq. (15)
    K = energy_matrix(L, p, alpha, beta)
    return dict(
        V=V,
        params=t[known],
        inserted=t[inserted],
        L=L,
        rms=math.sqrt(EA),
        EA=EA,
        n_sub=n_sub,
        energy=float(np.einsum("id,ij,jd->", V, K, V)),
    )


def least_L(points, tolerance, **kw):
    """Smallest L (from 1 up, Schoenberg-Whitney permitting) whose rms_error <= tolerance."""
    P = np.asarray(points)
    m = P.shape[0]
    n_sub = adp_counts(P, kw.get("parameterization", "chord")) if kw.get("adp", True) else np.ones(m - 1, dtype=int)
    N = m + int(np.sum(n_sub - 1))
    for L in range(1, N - kw.get("p", 3) + 1):
        if fair_approximate_curve(P, L, **kw)["rms"] <= tolerance:
            return L
    return None


# --------------------------------------------------------------------------------------------
# Curvature (analytic formulas on derivatives)
# --------------------------------------------------------------------------------------------
def curve_curvature(d1, d2, d3=None):
    d1, d2 = np.atleast_2d(d1), np.atleast_2d(d2)
    sp_ = np.linalg.norm(d1, axis=1)
    if d1.shape[1] == 2:
        return dict(curvature=(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp_**3)
    c = np.cross(d1, d2)
    out = dict(curvature=np.linalg.norm(c, axis=1) / sp_**3)
    if d3 is not None:
        out["torsion"] = np.einsum("ij,ij->i", c, np.atleast_2d(d3)) / np.einsum("ij,ij->i", c, c)
    return out


def count_inflections(kappa, threshold=1e-9):
    """Sign changes of the signed curvature, ignoring samples with |kappa| below threshold."""
    k = np.asarray(kappa)
    s = np.sign(k[np.abs(k) > threshold])
    return int(np.sum(s[1:] != s[:-1]))


# --------------------------------------------------------------------------------------------
# Surfaces, paper section 3 (eq. 18-24), literal two passes
# --------------------------------------------------------------------------------------------
def grid_adp_counts(grid, parameterization="chord"):
    """Per-interval counts along u: max over the columns (isoparametric curves); along v: over rows."""
    G = np.asarray(grid, dtype=float)
    nu = np.max([adp_counts(G[:, j], parameterization) for j in range(G.shape[1])], axis=0)
    nv = np.max([adp_counts(G[i, :], parameterization) for i in range(G.shape[0])], axis=0)
    return nu, nv


def _interp_curve_operator(known, N, alpha, beta, p, kind="paper"):
    """Matrices of the curve problem: A, and F with P_full = F @ P_known (eq. 8, 11 linear map)."""
    A, point_rows, _ = interp_system(N, p, kind)
    n = A.shape[0]
    known_rows = point_rows[np.asarray(known)]
    unknown_rows = np.setdiff1d(np.arange(n), known_rows)
    D = np.zeros((n, unknown_rows.size))
    D[unknown_rows, np.arange(unknown_rows.size)] = 1.0
    E0 = np.zeros((n, known_rows.size))  # D0 = E0 @ P_known
    E0[known_rows, np.arange(known_rows.size)] = 1.0
    Ainv = np.linalg.inv(A)
    KA = Ainv.T @ energy_matrix(N - 1, p, alpha, beta) @ Ainv
    Xop = -np.linalg.solve(D.T @ KA @ D, D.T @ KA @ E0)  # eq. (24): X = Xop @ P_known
    return A, D @ Xop + E0


def _grid_layout(grid, parameterization, adp):
    """The grid as floats, its shape, ADP counts per direction, known/inserted indices and (Nu, Nv)."""
    G = np.asarray(grid, dtype=float)
    mu, mv = G.shape[:2]
    if adp:
        nsu, nsv = grid_adp_counts(G, parameterization)
    else:
        nsu, nsv = np.ones(mu - 1, int), np.ones(mv - 1, int)
    ku, iu = layout(nsu)
    kv, iv = layout(nsv)
    return G, mu, mv, (nsu, nsv), (ku, iu), (kv, iv), mu + iu.size, mv + iv.size


def fair_interpolate_surface(grid, *, alpha=(1.0, 1.0), beta=(1.0, 1.0), parameterization="chord", adp=True, p=3):
    """Two passes of eq. (24) on the data array D (end-condition rows/cols included), then (18)."""
    G, mu, mv, (nsu, nsv), (ku, iu), (kv, iv), Nu, Nv = _grid_layout(grid, parameterization, adp)
    Au, Fu = _interp_curve_operator(ku, Nu, alpha[0], beta[0], p)
    Av, Fv = _interp_curve_operator(kv, Nv, alpha[1], beta[1], p)
    # pass 1: every measured column along u, the shared u-system
    D1 = np.stack([Fu @ G[:, j, :] for j in range(mv)], axis=1)  # (Nu+p-1, mv, 3)
    # pass 2: every row of the u-filled array (measured, inserted, end-condition rows) along v
    D = np.stack([Fv @ D1[i] for i in range(D1.shape[0])], axis=0)  # (Nu+p-1, Nv+p-1, 3)
    Aui, Avi = np.linalg.inv(Au), np.linalg.inv(Av)
    V = np.einsum("ab,bcd,ec->aed", Aui, D, Avi)  # V = Au^-1 D Av^-T
    return dict(
        V=V,
        params=(ku.astype(float), kv.astype(float)),
        inserted=(iu.astype(float), iv.astype(float)),
        L=(Nu - 1, Nv - 1),
        counts=(nsu, nsv),
    )


def _approx_curve_operator(known, N, L, alpha, beta, p):
    """Approximation curve problem: P_full (N) = F @ P_known, and M = A^-1 B^T (V = M P_full)."""
    known = np.asarray(known)
    unknown = np.setdiff1d(np.arange(N), known)
    t = np.arange(N) * (L / (N - 1))
    B = collocation(t, L, p)
    A = B.T @ B
    Ainv = np.linalg.inv(A)
    KA = Ainv.T @ energy_matrix(L, p, alpha, beta) @ Ainv
    D = B.T[:, unknown]
    D0op = B.T[:, known]
    F = np.zeros((N, known.size))
    F[known, np.arange(known.size)] = 1.0
    if unknown.size:
        F[unknown] = -np.linalg.solve(D.T @ KA @ D, D.T @ KA @ D0op)
    return F, Ainv @ B.T, t


def fair_approximate_surface(
    grid, Lu, Lv, *, alpha=(1.0, 1.0), beta=(1.0, 1.0), parameterization="chord", adp=True, p=3
):
    G, mu, mv, (nsu, nsv), (ku, iu), (kv, iv), Nu, Nv = _grid_layout(grid, parameterization, adp)
    Fu, Mu, tu = _approx_curve_operator(ku, Nu, Lu, alpha[0], beta[0], p)
    Fv, Mv, tv = _approx_curve_operator(kv, Nv, Lv, alpha[1], beta[1], p)
    P1 = np.stack([Fu @ G[:, j, :] for j in range(mv)], axis=1)  # pass 1 (Nu, mv, 3)
    P = np.stack([Fv @ P1[i] for i in range(Nu)], axis=0)  # pass 2 (Nu, Nv, 3)
    V = np.einsum("ab,bcd,ec->aed", Mu, P, Mv)  # tensor least squares
    W = np.einsum("ia,abd,jb->ijd", collocation(tu[ku], Lu, p), V, collocation(tv[kv], Lv, p))
    return dict(V=V, params=(tu[ku], tv[kv]), inserted=(tu[iu], tv[iv]), P=P, rms_grid=W - G)


def surface_eval(V, u, v, p=3, du=0, dv=0):
    V = np.asarray(V)
    Lu, Lv = V.shape[0] - p, V.shape[1] - p
    return np.einsum("ia,abd,jb->ijd", collocation(u, Lu, p, du), V, collocation(v, Lv, p, dv))


def surface_curvature(ru, rv, ruu, ruv, rvv):
    """K, H, k1 >= k2 with n = ru x rv / |.|, H = (EN - 2FM + GL) / (2(EG - F^2))."""
    n = np.cross(ru, rv)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    E = np.sum(ru * ru, -1)
    F = np.sum(ru * rv, -1)
    G = np.sum(rv * rv, -1)
    L_ = np.sum(ruu * n, -1)
    M = np.sum(ruv * n, -1)
    N_ = np.sum(rvv * n, -1)
    den = E * G - F**2
    K = (L_ * N_ - M**2) / den
    H = (E * N_ - 2 * F * M + G * L_) / (2 * den)
    disc = np.sqrt(np.maximum(H**2 - K, 0.0))
    return dict(gaussian=K, mean=H, k1=H + disc, k2=H - disc)


# --------------------------------------------------------------------------------------------
# Masked surface interpolation: dense KKT
# --------------------------------------------------------------------------------------------
def thin_plate_matrix(Lu, Lv, p=3, alpha=1.0, beta=1.0):
    """Row-major vec(V): alpha(|w_u|^2+|w_v|^2) + beta(|w_uu|^2 + 2|w_uv|^2 + |w_vv|^2)."""
    G0u, G1u, G2u = (assemble(Lu, p, d) for d in (0, 1, 2))
    G0v, G1v, G2v = (assemble(Lv, p, d) for d in (0, 1, 2))
    return alpha * (np.kron(G1u, G0v) + np.kron(G0u, G1v)) + beta * (
        np.kron(G2u, G0v) + 2 * np.kron(G1u, G1v) + np.kron(G0u, G2v)
    )


def paper_energy_matrix(Lu, Lv, p=3, alpha=(1.0, 1.0), beta=(1.0, 1.0)):
    """Product functional (16) with c1..c4 of the Appendix = K_u (x) K_v."""
    Ku = energy_matrix(Lu, p, alpha[0], beta[0])
    Kv = energy_matrix(Lv, p, alpha[1], beta[1])
    return np.kron(Ku, Kv)


def masked_interpolation_free_ends(grid, mask, K, *, alpha=(1.0, 1.0), beta=(1.0, 1.0), p=3):
    """The masked interpolation of the paper's separable form: V = A_u^-1 (F_u Z F_v^T) A_v^-T (the dense
    eq. 9-11 along each grid line, end conditions free), with the missing cells of Z the minimisers of
    vec(V)^T K vec(V).  Dense: V is linear in Z, so the minimiser is a small least-squares problem."""
    nu, nv = mask.shape
    Au, Fu = _interp_curve_operator(np.arange(nu), nu, alpha[0], beta[0], p)
    Av, Fv = _interp_curve_operator(np.arange(nv), nv, alpha[1], beta[1], p)
    T = np.kron(np.linalg.inv(Au) @ Fu, np.linalg.inv(Av) @ Fv)  # vec(V) = T vec(Z), row-major
    known = mask.ravel()
    Z = np.asarray(grid, float).reshape(-1, 3).copy()
    Tm, Tk = T[:, ~known], T[:, known]
    Z[~known] = -np.linalg.solve(Tm.T @ K @ Tm, Tm.T @ K @ Tk @ Z[known])
    return (T @ Z).reshape(nu + p - 1, nv + p - 1, 3), Tm


# --------------------------------------------------------------------------------------------
# Fair interpolation with additional control points (ACP, the paper's baseline of Table 3 and
# Fig. 4b): any knot vector, the basis by the Cox-de Boor recursion, energy (1) by Gauss quadrature
# --------------------------------------------------------------------------------------------
def cox_de_boor(x, knots, p: int, d: int = 0) -> np.ndarray:
    """Dense (len(x), len(knots) - p - 1) matrix of B_{j,p}^(d)(x) on the knot vector ``knots``.

    Degree 0 is the indicator of [t_j, t_{j+1}) (the last non-empty interval of the domain closed on the
    right); higher degrees by the recursion B_{j,k} = w_{j,k} B_{j,k-1} + (1 - w_{j+1,k}) B_{j+1,k-1},
    derivatives by B'_{j,k} = k (B_{j,k-1} / (t_{j+k} - t_j) - B_{j+1,k-1} / (t_{j+k+1} - t_{j+1})),
    with 0/0 = 0.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    t = np.asarray(knots, dtype=float)

    def ratio(a, b):
        return np.divide(a, b, out=np.zeros(np.broadcast(a, b).shape), where=b != 0)

    def basis(k, dd):
        if k == 0:
            B = ((t[None, :-1] <= x[:, None]) & (x[:, None] < t[None, 1:])).astype(float)
            end = t[-p - 1]  # the domain's right end belongs to its last interval
            last = np.flatnonzero(t[:-1] < end)[-1]
            B[x == end, :] = 0.0
            B[x == end, last] = 1.0
            return B
        prev = basis(k - 1, dd - 1 if dd else 0)
        j = np.arange(t.size - k - 1)
        if dd:
            return k * (ratio(prev[:, j], t[j + k] - t[j]) - ratio(prev[:, j + 1], t[j + k + 1] - t[j + 1]))
        left = ratio(x[:, None] - t[j], t[j + k] - t[j]) * prev[:, j]
        right = ratio(t[j + k + 1] - x[:, None], t[j + k + 1] - t[j + 1]) * prev[:, j + 1]
        return left + right

    if d > p:
        return np.zeros((x.size, t.size - p - 1))
    return basis(p, d)


def quadrature_energy_matrix(knots, p: int, alpha: float, beta: float) -> np.ndarray:
    """K = int alpha B'B'^T + beta B''B''^T over the domain [t_p, t_{n}] (eq. 1, 5), by Gauss-Legendre
    quadrature of p + 2 nodes on every knot interval (exact: the integrands are polynomials of degree
    at most 2p - 2 there)."""
    t = np.asarray(knots, dtype=float)
    xg, wg = np.polynomial.legendre.leggauss(p + 2)
    n = t.size - p - 1
    K = np.zeros((n, n))
    for a, b in zip(t[p:n], t[p + 1 : n + 1]):
        if b <= a:
            continue
        x = 0.5 * (a + b) + 0.5 * (b - a) * xg
        w = 0.5 * (b - a) * wg
        for weight, d in ((alpha, 1), (beta, 2)):
            if weight:
                D = cox_de_boor(x, t, p, d)
                K += weight * (D.T * w) @ D
    return K


def acp_knots(params, p: int = 3) -> np.ndarray:
    """The knots of fair interpolation with ACP: the data parameters and two more knots at the thirds of
    every data interval, extended by p knots at each end spaced like the end intervals' thirds."""
    u = np.asarray(params, dtype=float)
    h = np.diff(u)
    inner = np.sort(np.r_[u, u[:-1] + h / 3, u[:-1] + 2 * h / 3])
    lo = inner[0] - (h[0] / 3) * np.arange(p, 0, -1)
    hi = inner[-1] + (h[-1] / 3) * np.arange(1, p + 1)
    return np.r_[lo, inner, hi]


def fair_interpolate_acp(points, params, *, alpha=1.0, beta=1.0, p=3):
    """Dense KKT of  min sum_d V_d^T K V_d  subject to  B V = P  on :func:`acp_knots` of ``params``.

    Stationarity of the Lagrangian V^T K V - 2 Lambda^T (B V - P) gives [[K, B^T], [B, 0]] [V; -Lambda]
    = [0; P].  Returns dict(V, knots, K, energy).
    """
    P = np.asarray(points, dtype=float)
    knots = acp_knots(params, p)
    K = quadrature_energy_matrix(knots, p, alpha, beta)
    B = cox_de_boor(params, knots, p)
    n, m = K.shape[0], B.shape[0]
    M = np.block([[K, B.T], [B, np.zeros((m, m))]])
    sol = np.linalg.solve(M, np.vstack([np.zeros((n, P.shape[1])), P]))
    V = sol[:n]
    return dict(V=V, knots=knots, K=K, energy=float(np.einsum("id,ij,jd->", V, K, V)))
