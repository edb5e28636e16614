"""Peak-to-peak (L-infinity to L-infinity) gains of stable linear systems, rigorously enclosed.

For x' = A x + B d, x(0) = 0, y = C x, A Hurwitz, and every measurable input with |d_l(t)| <= 1,

    |y_k(t)| = |int_0^t sum_l h_kl(t - s) d_l(s) ds| <= g_k := sum_l int_0^inf |h_kl(u)| du,
    h(t) = C exp(A t) B,

and d_l(s) = sign h_kl(T - s) gives y_k(T) = sum_l int_0^T |h_kl|, which tends to g_k: g_k is the
induced L-infinity gain of output k (the L1 norm of its impulse-response row), the *exact* worst
case over all inputs, not just a bound (the induced norm of a convolution on L-infinity is the
L1 norm of its kernel; e.g. Desoer and Vidyasagar, "Feedback systems: input-output
properties", 1975; Dahleh and Diaz-Bobillo, "Control of uncertain systems: a linear
programming approach", 1995). Any valid bound on sup_t |y_k|, e.g. an invariant ellipsoid's,
is >= g_k.

:func:`l1_gain` encloses g_k from above and below:

1. **Decay certificate** (:func:`decay_certificate`): P > 0 and beta > 0 with
   He(P A) + 2 beta P < 0, checked exactly by :func:`hybridwalk.switched.check.verify` (rational
   LDL^T). Then ||exp(A t) x||_P <= exp(-beta t) ||x||_P, so for any c, x and t >= 0,
   |c^T exp(A t) x| <= ||c||_P^-1 ||x||_P exp(-beta t) (Cauchy-Schwarz in the P inner product).
   P is the Gram matrix of a real modal basis (P = (T T^T)^-1, A T = T blockdiag of the real
   Jordan blocks: beta is then nearly the spectral abscissa and the norms are tight), or, should
   that not verify, the solution of a Lyapunov equation. Everything runs in balanced coordinates
   (an exact power-of-2 diagonal similarity, which leaves h unchanged).
2. **Grid values in ball arithmetic** (python-flint arb, :data:`hybridwalk.bounds.exact.ARB_PREC`
   bits): on t_i = i delta (delta a power of 2), enclosures of h(t_i) and of the *exact* interval
   integrals J_i = int_{t_i}^{t_i + delta} h = C Phi_delta exp(A t_i) B, with
   Phi_delta = int_0^delta exp(A s) ds the top-right block of exp([[A, I], [0, 0]] delta)
   (Van Loan 1978). exp(A t_i) = exp(A m K delta) exp(A r delta) (i = m K + r); each factor is a
   product of at most log2(#grid) directly exponentiated powers exp(A 2^b delta)
   (``arb_mat.exp``), so ball radii do not compound along the grid (no wrapping effect).
3. **Sign of h between grid points**: on an interval I = [a, a + eta], h = l + rho with l the
   chord of h (the linear interpolant of its end values) and |rho| <= eta^2/8 sup_I |h''|. The
   same chord argument applied to h'' = c^T A^2 exp(A t) b, with step 1 for its second
   derivative h'''' = c^T A^4 exp(A t) b, gives sup_I |h''| <= max(|h''(a)|, |h''(a + eta)|)
   + eta^2/8 ||A^T^4 c||_P^-1 ||b||_P exp(-beta a) (the grid carries c^T A^2 exp(A t_i) B too),
   hence a bound theta on |rho|. If both end values of h exceed theta with one sign, h keeps
   that sign on I and int_I |h| = |J_I| exactly (up to the radii). Otherwise I is split once
   into 2^L pieces of length eta = delta / 2^L (the same enclosures at the finer step), and a
   piece still undecided contributes int |l| + eta theta to the upper bound (|J| to the lower).
4. **Tail**: int_{T_f}^inf |c^T exp(A t) b| dt <= ||c||_P^-1 ||exp(A T_f) b||_P / beta.

The lower bound is sum_I |J_I| over [0, T_f] (|int_I h| <= int_I |h|), so the gap between the
two bounds is the undecided pieces' theta terms plus the tail: the report can state how tight
the upper bound is. All sums, comparisons and norms are ball operations; the outputs are the
balls' outer ends rounded outward to binary64.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import flint
import numpy as np
import scipy.linalg

from hybridwalk.bounds.exact import ARB_PREC, arb_matrix, arb_precision
from hybridwalk.switched.check import verify
from hybridwalk.switched.systems import SwitchedSystem

__all__ = ["PeakGain", "l1_gain", "decay_certificate", "DECAY_FRACTIONS"]

#: Decay rates tried for the certificate P, as fractions of the spectral abscissa |max Re lambda|.
DECAY_FRACTIONS = (0.99, 0.9, 0.5)


@dataclass(frozen=True)
class PeakGain:
    """Rigorous enclosure lower <= g_k <= upper of the peak-to-peak gain of each output k (module
    docstring), per unit bound on every input. ``entry_upper`` / ``entry_lower``: the same for
    each int_0^inf |h_kl| (output x input); ``tail``: the part of ``upper`` beyond the horizon;
    ``undecided``: pieces bounded by int |l| + eta theta; ``P``, ``decay_rate``, ``lyapunov``:
    the decay certificate (in the original coordinates) and how it was found."""

    upper: np.ndarray
    lower: np.ndarray
    entry_upper: np.ndarray
    entry_lower: np.ndarray
    tail: np.ndarray
    horizon: float
    step: float
    refine: int
    undecided: int
    decay_rate: float
    lyapunov: str
    P: np.ndarray
    verified: bool
    message: str


# ---------------------------------------------------------------------------- certificate


def _modal_gram(A: np.ndarray) -> np.ndarray | None:
    """(T T^T)^-1 for a real modal basis T of A (columns: real eigenvectors, and Re / Im of one
    eigenvector of each complex pair), scaled by a power of 2; None if A has no such basis."""
    lam, V = np.linalg.eig(A)
    cols = []
    for k in range(len(lam)):
        if lam[k].imag == 0:
            cols.append(V[:, k].real)
        elif lam[k].imag > 0:
            cols += [V[:, k].real, V[:, k].imag]
    if len(cols) != len(A):
        return None
    T = np.column_stack(cols)
    if not np.linalg.cond(T) < 1e12:          # also catches inf / nan
        return None
    Ti = np.linalg.inv(T)
    P = Ti.T @ Ti
    return (P + P.T) / 2 * 2.0 ** -np.round(np.log2(np.abs(P).max()))


def _lyapunov_gram(A: np.ndarray, beta: float) -> np.ndarray:
    """The solution of (A + beta I)^T P + P (A + beta I) = -I."""
    S = A + beta * np.eye(len(A))
    P = scipy.linalg.solve_continuous_lyapunov(S.T, -np.eye(len(A)))
    return (P + P.T) / 2


def decay_certificate(A: np.ndarray) -> tuple[np.ndarray, float, str] | None:
    """(P, beta, how) with P > 0 and He(P A) + 2 beta P < 0, checked in floating point and
    exactly (:func:`hybridwalk.switched.check.verify`), beta the largest of :data:`DECAY_FRACTIONS`
    times the spectral abscissa that verifies; None if A is not Hurwitz or nothing verifies."""
    abscissa = -float(np.linalg.eigvals(A).real.max())
    if not abscissa > 0:
        return None
    system = SwitchedSystem({"m": (A,)}, {})
    modal = _modal_gram(A)
    for frac in DECAY_FRACTIONS:
        beta = frac * abscissa
        for how, P in (("modal", modal), ("lyapunov equation", _lyapunov_gram(A, beta))):
            if P is not None and verify(system, {"m": P}, decay_rate=beta, exact=True).ok:
                return P, beta, how
    return None


# ------------------------------------------------------------------------ ball helpers


def _up(x: flint.arb) -> float:
    """A binary64 number >= every point of the ball x."""
    u = x.upper()
    f = float(u)
    return f if flint.arb(f) >= u else float(np.nextafter(f, np.inf))


def _down(x: flint.arb) -> float:
    """A binary64 number <= every point of the ball x."""
    return -_up(-x)


def _hstack(mats: list[flint.arb_mat]) -> flint.arb_mat:
    rows = [m.tolist() for m in mats]
    return flint.arb_mat([list(itertools.chain.from_iterable(r[i] for r in rows)) for i in range(mats[0].nrows())])


def _vstack(mats: list[flint.arb_mat]) -> flint.arb_mat:
    return flint.arb_mat([row for m in mats for row in m.tolist()])


def _quadratic(X: flint.arb_mat, P: flint.arb_mat) -> list[flint.arb]:
    """sqrt(x^T P x) for each column x of X (P > 0: the ball is cut at 0 before the root)."""
    Q = X.transpose() * P * X
    return [Q[i, i].nonnegative_part().sqrt() for i in range(Q.nrows())]


def _doubling(A: flint.arb_mat, step: float, count: int) -> list[flint.arb_mat]:
    """exp(A 2^b step) for 2^b < count, each exponentiated directly."""
    return [(A * flint.arb(step * 2.0 ** b)).exp() for b in range(max(1, (count - 1).bit_length()))]


def _table(powers: list[flint.arb_mat], count: int, start: flint.arb_mat, left: bool) -> list[flint.arb_mat]:
    """exp(A i step) start (or start exp(A i step) when ``left``) for i < count, ``powers`` from
    :func:`_doubling`. Entry i is one product away from entry i - 2^b (b its lowest set bit), so
    it is at most popcount(i) <= log2(count) products deep."""
    out = [start]
    for i in range(1, count):
        b = (i & -i).bit_length() - 1
        prev = out[i - (1 << b)]
        out.append(prev * powers[b] if left else powers[b] * prev)
    return out


def _integral(A: flint.arb_mat, step: float) -> flint.arb_mat:
    """Phi = int_0^step exp(A s) ds: the top-right block of exp([[A, I], [0, 0]] step)."""
    n = A.nrows()
    Z = flint.arb_mat(2 * n, 2 * n)
    for i in range(n):
        for j in range(n):
            Z[i, j] = A[i, j]
        Z[i, n + i] = 1
    E = (Z * flint.arb(step)).exp()
    return flint.arb_mat([[E[i, n + j] for j in range(n)] for i in range(n)])


# -------------------------------------------------------------------------- the bound


class _Grid:
    """Enclosures of exp(A t_i) B, t_i = i delta for i = m K + r <= count (step 2 of the module
    docstring): the factors F_m = exp(A m K delta) and R_r = exp(A r delta) B."""

    def __init__(self, A: flint.arb_mat, B: flint.arb_mat, delta: float, count: int):
        self.K = 1 << max(1, math.ceil(math.log2(count + 1) / 2))
        self.M = count // self.K + 1
        eye = flint.arb_mat(A.nrows(), A.nrows())
        for i in range(A.nrows()):
            eye[i, i] = 1
        self.R = _table(_doubling(A, delta, self.K), self.K, B, left=False)
        self.F = _table(_doubling(A, delta * self.K, self.M), self.M, eye, left=True)

    def values(self, G: flint.arb_mat | None = None) -> np.ndarray:
        """G exp(A t_i) B (G = I if None) at every grid point: an object array [row, col, i] of
        balls, from one product of stack_m (G F_m) and [R_0 ... R_K-1] (block (m, r) is i = m K + r)."""
        V = np.array((_vstack([F if G is None else G * F for F in self.F]) * _hstack(self.R)).tolist(), dtype=object)
        rows, cols = V.shape[0] // self.M, self.R[0].ncols()
        return V.reshape(self.M, rows, self.K, cols).transpose(1, 3, 0, 2).reshape(rows, cols, self.M * self.K)

    def state(self, i: int) -> flint.arb_mat:
        """exp(A t_i) B."""
        m, r = divmod(i, self.K)
        return self.F[m] * self.R[r]


def _lin_abs(a: flint.arb, b: flint.arb, eta: flint.arb) -> flint.arb:
    """A ball containing int_0^eta |l| for the linear l with l(0) = a, l(eta) = b."""
    if (a > 0 and b < 0) or (a < 0 and b > 0):
        return eta * (a * a + b * b) / (2 * (abs(a) + abs(b)))
    return eta * (abs(a) + abs(b)) / 2


def _sign(a: flint.arb, b: flint.arb, theta: flint.arb) -> bool:
    """True if both ends certainly exceed theta with one sign (h keeps its sign)."""
    return (a > theta and b > theta) or (a < -theta and b < -theta)


def _theta(a2: flint.arb, b2: flint.arb, m4: flint.arb, e2: flint.arb) -> flint.arb:
    """theta = e2 (max(|h''(a)|, |h''(b)|) + m4) >= eta^2/8 sup_I |h''| (step 3), with
    e2 = eta^2/8 and m4 >= eta^2/8 sup_I |h''''|: h'' differs from its chord by at most m4."""
    return e2 * (abs(a2).max(abs(b2)) + m4)


def l1_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, *, step: float = 2.0 ** -9, refine: int = 2,
            tail_tol: float = 1e-6, prec: int = ARB_PREC) -> PeakGain:
    """Rigorous bounds lower <= g <= upper on the peak-to-peak gains g_k = sum_l int_0^inf
    |(C exp(A t) B)_kl| dt (module docstring).

    step     : grid step delta (rounded down to a power of 2)
    refine   : undecided intervals are split once into 2^refine pieces
    tail_tol : the horizon T_f (a multiple of delta) makes the decay envelope's tail at most
               tail_tol times ||c||_P^-1 ||b||_P / beta
    """
    A, B, C = (np.atleast_2d(np.asarray(X, float)) for X in (A, B, C))
    nout, nin = C.shape[0], B.shape[1]
    _, (s, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    if not np.all(np.frexp(s)[0] == 0.5):
        raise ValueError("balancing must scale by powers of 2")
    Ab, Bb, Cb = A * s[None, :] / s[:, None], B / s[:, None], C * s[None, :]   # exact: h unchanged
    cert = decay_certificate(Ab)
    if cert is None:
        inf = np.full(nout, np.inf)
        return PeakGain(inf, np.zeros(nout), np.full((nout, nin), np.inf), np.zeros((nout, nin)), inf, 0.0, step,
                        refine, 0, 0.0, "", np.zeros_like(A), False, "no verified decay certificate (A Hurwitz?)")
    Pb, beta, how = cert
    delta = 2.0 ** math.floor(math.log2(step))
    count = max(1, math.ceil(math.log(1 / tail_tol) / (beta * delta)))
    with arb_precision(prec):
        a, b, c, P = arb_matrix(Ab), arb_matrix(Bb), arb_matrix(Cb), arb_matrix(Pb)
        Pinv = P.inv()
        nb, nc = _quadratic(b, P), _quadratic(c.transpose(), Pinv)
        n4 = _quadratic((c * a * a * a * a).transpose(), Pinv)
        fb = flint.arb(beta)
        grid = _Grid(a, b, delta, count)
        upper, lower, undecided = _accumulate(a, c, grid, count, delta, refine, nb, n4, fb)
        tail_b = _quadratic(grid.state(count), P)
        tail = np.array([[nc[k] * tail_b[l] / fb for l in range(nin)] for k in range(nout)], dtype=object)
        upper = upper + tail
        up = np.vectorize(_up, otypes=[float])(upper)
        lo = np.maximum(np.vectorize(_down, otypes=[float])(lower), 0.0)
        rows_up = np.array([_up(sum(upper[k], flint.arb(0))) for k in range(nout)])
        rows_lo = np.array([max(_down(sum(lower[k], flint.arb(0))), 0.0) for k in range(nout)])
        tails = np.array([_up(sum(tail[k], flint.arb(0))) for k in range(nout)])
    P = Pb / s[:, None] / s[None, :]          # x = D z: z^T Pb z = x^T D^-1 Pb D^-1 x
    ok = bool(np.all(np.isfinite(rows_up)))
    msg = (f"{how} P verified exactly at beta = {beta:.6g}; horizon {count * delta:.6g} s, step 2^{int(math.log2(delta))}, "
           f"{undecided} undecided pieces of 2^{int(math.log2(delta)) - refine} s")
    return PeakGain(rows_up, rows_lo, up, lo, tails, count * delta, delta, refine, undecided, beta, how, P, ok,
                    msg if ok else "non-finite bound: " + msg)


def _accumulate(a, c, grid: _Grid, count: int, delta: float, refine: int, nb, n4, beta):
    """Steps 2-3 of the module docstring: per entry (k, l), balls containing an upper and a
    lower bound of int_0^{count delta} |h_kl| (object arrays), and the number of undecided pieces."""
    nout, nin = c.nrows(), len(nb)
    c2 = c * a * a
    coarse = grid.values(_vstack([c, c * _integral(a, delta), c2]))
    env = [(-beta * flint.arb(i * delta)).exp() for i in range(count)]
    upper = np.full((nout, nin), flint.arb(0), dtype=object)
    lower = np.full((nout, nin), flint.arb(0), dtype=object)
    pending: dict[tuple[int, int], list[int]] = {}
    eighth = flint.arb(1) / 8
    d2 = flint.arb(delta) ** 2 * eighth
    for k in range(nout):
        for l in range(nin):
            h, J, h2 = coarse[k, l], coarse[nout + k, l], coarse[2 * nout + k, l]
            m4 = d2 * n4[k] * nb[l]
            total = flint.arb(0)
            for i in range(count):
                if _sign(h[i], h[i + 1], _theta(h2[i], h2[i + 1], m4 * env[i], d2)):
                    total += abs(J[i])
                else:
                    pending.setdefault((k, l), []).append(i)
            upper[k, l], lower[k, l] = total, total
    undecided = 0
    if not pending:
        return upper, lower, undecided
    pieces = 1 << refine
    eta = flint.arb(delta / pieces)
    e2 = eta ** 2 * eighth
    # rows [h; J; h''] of every output at the start of piece p: (c; c Phi_eta; c A^2) exp(A p eta)
    sub = [S.tolist() for S in _table(_doubling(a, delta / pieces, pieces), pieces,
                                      _vstack([c, c * _integral(a, delta / pieces), c2]), left=True)]
    R = [X.tolist() for X in grid.R]
    for (k, l), where in pending.items():
        Gk = flint.arb_mat([S[r] for S in sub for r in (k, nout + k, 2 * nout + k)])
        m4 = e2 * n4[k] * nb[l]
        for m, group in itertools.groupby(where, key=lambda i: i // grid.K):
            points = list(group)
            Y = flint.arb_mat([[R[i % grid.K][r][l] for i in points] for r in range(a.nrows())])
            fine = np.array((Gk * grid.F[m] * Y).tolist(), dtype=object)
            for col, i in enumerate(points):
                h = list(fine[0::3, col]) + [coarse[k, l, i + 1]]
                h2 = list(fine[2::3, col]) + [coarse[2 * nout + k, l, i + 1]]
                for p in range(pieces):
                    J = abs(fine[3 * p + 1, col])
                    lower[k, l] += J
                    theta = _theta(h2[p], h2[p + 1], m4 * env[i], e2)
                    if _sign(h[p], h[p + 1], theta):
                        upper[k, l] += J
                    else:
                        upper[k, l] += _lin_abs(h[p], h[p + 1], eta) + eta * theta
                        undecided += 1
    return upper, lower, undecided
