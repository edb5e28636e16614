"""The Hessian bound alpha of Theorems 1 and 2 (docs/design.md §4, §5), certified.

    alpha(box) = sup_{q in box} ||d tau_g/dq (q)||_2          (paper eq. (6); symmetric matrix)

* **Lower bound**: seeded vectorised sampling of the box, then bounded local ascent (scipy TNC,
  analytic gradient d|lambda|/dq = sign(lambda) x^T (dH/dq) x) from the best samples and from the
  structured candidates (every w_m at its largest or smallest value, clipped to the box). The
  best point is the ``witness`` and ``lower == ||d tau_g/dq (witness)||_2`` evaluated in floats.
* **Upper bound**: branch and bound over q-boxes. The root box gets a rigorous bound from
  :mod:`hybridwalk.bounds.enclosure`; if that is > (1 + tol) * lower, boxes are bisected (breadth
  first) and each child is *tested* against the level (1 + tol) * lower by a certified test (the
  vertex form (*) of :mod:`hybridwalk.bounds.enclosure`, then its mean-value form; each a floating-point
  Cholesky test with a rigorous backward-error bound, :mod:`hybridwalk.bounds.interval`). A child that
  passes is closed at that level; ``upper`` is the largest level (or bound) of a closed box, and
  open boxes left when a budget runs out are bounded too, so the boxes always cover the whole
  box and ``upper`` is a bound however the run ends. Converged, upper / lower <= 1 + tol.
* Boxes: ``"limits"`` (the mode's joint-limit box, its own coordinates), ``"torus"`` (every q; the
  box [-pi, pi]^n with pi rounded up, enough since d tau_g/dq is 2 pi-periodic in each q_i), or
  an explicit (n, 2) array.

:func:`certify_min_eigenvalue` certifies lambda_min(T - blkdiag(d tau_g/dq (q), 0)) >= c on a box,
condition (a') of docs/design.md §4, by the same machinery.

>>> from hybridwalk.model.chain import load_model
>>> from hybridwalk.derivation.symbolic import derive
>>> r = alpha_bound(derive(load_model("pendulum1"), "ss"), box="torus")    # m g l_c = 4.905
>>> r.status, r.lower, bool(4.905 <= r.upper <= 4.905 * (1 + 1e-11))
('converged', 4.905, True)

Each result has :meth:`BoxSearch.to_record`, its record in certificate.json (no wall time, so a
regenerated certificate is the same file), beside :meth:`BoxSearch.to_dict` (``bound --json``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar, Literal

import numpy as np
from scipy.optimize import minimize

from hybridwalk.bounds.budgets import DEFAULTS
from hybridwalk.bounds.enclosure import HessianEnclosure, enclosure_for
from hybridwalk.errors import OptionError
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.verdicts import Verdict

__all__ = ["BoxSearch", "AlphaBound", "EigenCertificate", "alpha_bound", "certify_min_eigenvalue", "box_bounds",
           "hessian_norm", "DEFAULTS", "local_search", "structured_seeds", "alpha_objective", "check_search"]


_PI_UP = float(np.nextafter(math.pi, math.inf))
Progress = Callable[[int, float, int], None]   # (boxes processed, best value, open boxes) -> None


@dataclass(frozen=True, eq=False, kw_only=True)
class BoxSearch:
    """The fields common to :class:`AlphaBound` and :class:`EigenCertificate`: one branch and bound
    over a box.

    model, mode, box : what was searched; box_bounds the (n, 2) box itself
    lower, upper     : the bracket of the searched quantity (which one is rigorous, which attained
                       at ``witness``, a point of the box, is said by each subclass)
    method           : how the rigorous side was obtained; ``tol`` the tolerance asked for
    status, message  : how the run ended, in one word and in one line
    boxes_processed, seconds : the work done (wall-clock seconds, search included)

    A subclass's own fields name, in their ``after`` metadata, the field they follow in
    :meth:`to_dict` (so its keys keep their documented order); its ``RECORD_KEYS`` are the keys of
    :meth:`to_record`, in their order.
    """

    RECORD_KEYS: ClassVar[tuple[str, ...]] = ()

    model: str
    mode: str
    box: str
    box_bounds: np.ndarray = field(repr=False)
    lower: float
    upper: float
    witness: np.ndarray
    method: str
    tol: float
    status: str
    message: str
    boxes_processed: int
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        extra = [f for f in fields(self) if "after" in f.metadata]
        order = []
        for f in fields(self):
            if "after" not in f.metadata:
                order += [f.name] + [e.name for e in extra if e.metadata["after"] == f.name]
        d = {k: getattr(self, k) for k in order}
        d["box_bounds"], d["witness"] = self.box_bounds.tolist(), self.witness.tolist()
        return d

    def to_record(self) -> dict[str, Any]:
        """The certificate.json record: the keys ``RECORD_KEYS`` as plain data (no wall time, no
        model or mode name: the record sits under its mode and box)."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in ((k, getattr(self, k)) for k in self.RECORD_KEYS)}


@dataclass(frozen=True, eq=False, kw_only=True)
class AlphaBound(BoxSearch):
    """alpha on one box: ``lower <= sup ||d tau_g/dq||_2 <= upper``.

    lower     : attained, ``||d tau_g/dq (witness)||_2`` (float evaluation); witness in the box
    upper     : rigorous (branch and bound, certified tests, outward rounding); ``method`` says how
    gap       : upper / lower - 1, the tolerance reached (``tol`` was asked for)
    status    : "converged" (gap <= tol) or "budget_exhausted" (upper is still a bound)
    message   : one line, e.g. "upper/lower = 1.001000 <= 1 + 0.001"
    other fields as in :class:`BoxSearch`

    No ``verdict``: ``upper`` is a rigorous bound however the run ends, and the claims that use
    it (condition (a), :mod:`hybridwalk.per_mode.modes`) carry their own.
    """

    RECORD_KEYS: ClassVar[tuple[str, ...]] = ("lower", "upper", "witness", "method", "tol", "gap", "status",
                                              "message", "boxes_processed", "box_bounds")
    gap: float = field(metadata={"after": "tol"})
    status: Literal["converged", "budget_exhausted"]


@dataclass(frozen=True, eq=False, kw_only=True)
class EigenCertificate(BoxSearch):
    """min over the box of lambda_min(A(q)), A(q) = T - blkdiag(d tau_g/dq (q), 0), against c.

    lower  : rigorous lower bound of that minimum (branch and bound)
    upper  : lambda_min(A(witness)), attained (float evaluation)
    margin : lower - c
    verdict: of the claim min lambda_min >= c (:mod:`hybridwalk.verdicts`): "certified" (lower >= c),
             "refuted" (x^T (A(witness) - c I) x < 0 for an explicit x, checked in interval
             arithmetic), "not_found" (lambda_min(A(witness)) < c in floating point only, not
             confirmed in interval arithmetic) or "budget_exhausted" (the budget ran out first)
    status : how the search ended: "converged" (it decided, or stopped at its witness) or
             "budget_exhausted"
    other fields as in :class:`BoxSearch`
    """

    RECORD_KEYS: ClassVar[tuple[str, ...]] = ("c", "lower", "upper", "margin", "witness", "method", "verdict",
                                              "status", "message", "boxes_processed")
    c: float = field(metadata={"after": "box_bounds"})
    margin: float = field(metadata={"after": "upper"})
    verdict: Verdict = field(metadata={"after": "tol"})
    status: Literal["converged", "budget_exhausted"]


def box_bounds(d: Derivation, box: str | np.ndarray = "limits") -> tuple[str, np.ndarray]:
    """(name, (n, 2) array) of a box: ``"limits"``, ``"torus"`` or an explicit array."""
    if isinstance(box, str):
        if box == "limits":
            return box, d.mode.limits.copy()
        if box == "torus":
            return box, np.tile([-_PI_UP, _PI_UP], (d.n, 1))
        raise OptionError(f"box must be 'limits', 'torus' or an (n, 2) array, got {box!r}")
    b = np.asarray(box, dtype=float)
    if b.shape != (d.n, 2) or not np.all(np.isfinite(b)) or not np.all(b[:, 0] <= b[:, 1]):
        raise OptionError(f"box must be an ({d.n}, 2) array of finite [lower, upper] with lower <= upper")
    return "custom", b.copy()


def hessian_norm(d: Derivation, q, *, method: str = "auto") -> np.ndarray:
    """||d tau_g/dq (q)||_2 for q of shape (n,) or (B, n) (float evaluation).

    >>> from hybridwalk.model.chain import load_model
    >>> from hybridwalk.derivation.symbolic import derive
    >>> float(hessian_norm(derive(load_model("pendulum1"), "ss"), [0.0]))
    4.905
    """
    return _norms(enclosure_for(d, method).hessians(np.atleast_2d(np.asarray(q, float))))[0].reshape(
        np.shape(q)[:-1])


def _norms(H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """max |eigenvalue|, its sign and its eigenvector, batched."""
    lam, V = np.linalg.eigh(H)
    top = np.abs(lam[..., -1]) >= np.abs(lam[..., 0])
    val = np.where(top, np.abs(lam[..., -1]), np.abs(lam[..., 0]))
    x = np.where(top[..., None], V[..., :, -1], V[..., :, 0])
    return val, np.where(top, 1.0, -1.0), x


def _batch(batch: int | None, n: int) -> int:
    if batch is None:
        return int(min(8192, max(256, 2 ** 18 // (n * n))))
    if not (isinstance(batch, int) and batch >= 1):
        raise OptionError(f"batch must be an integer >= 1, got {batch!r}")
    return batch


def check_search(samples: int, starts: int) -> None:
    for name, v in (("samples", samples), ("starts", starts)):
        if not (isinstance(v, int) and v >= 0):
            raise OptionError(f"{name} must be an integer >= 0, got {v!r}")


def _check_options(tol: float, max_boxes: int, max_seconds: float) -> None:
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise OptionError(f"tol must be a finite number > 0, got {tol!r}")
    if not (isinstance(max_boxes, int) and max_boxes >= 1):
        raise OptionError(f"max_boxes must be an integer >= 1, got {max_boxes!r}")
    if not (isinstance(max_seconds, (int, float)) and max_seconds > 0):
        raise OptionError(f"max_seconds must be > 0, got {max_seconds!r}")


# ----------------------------------------------------------------------- local search (lower)


def _ascend(f_and_grad, starts: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounded truncated Newton (scipy ``TNC``) *minimising* f from each start inside the box;
    returns (points, values), never worse than the starts. (TNC rather than L-BFGS-B: the latter
    spends most of its time in multi-threaded BLAS calls on these tiny problems.)"""
    pts, vals = [], []
    bounds = list(zip(lo, hi))
    for x0 in starts:
        x0 = np.clip(x0, lo, hi)
        res = minimize(f_and_grad, x0, jac=True, method="TNC", bounds=bounds,
                       options={"maxfun": 400, "ftol": 1e-15, "xtol": 1e-12, "gtol": 1e-12})
        x = np.clip(res.x, lo, hi)
        v, v0 = f_and_grad(x)[0], f_and_grad(x0)[0]
        pts.append(x if v <= v0 else x0)
        vals.append(min(v, v0))
    return np.array(pts), np.array(vals)


def local_search(objective, enc: HessianEnclosure, lo, hi, seeds, samples, starts, rng):
    """Best of seeded sampling plus local descent of ``objective`` (to minimise, batched)."""
    Q = rng.uniform(lo, hi, size=(samples, len(lo)))
    if len(seeds):
        Q = np.vstack([np.clip(seeds, lo, hi), Q])
    v = objective(Q)
    best = np.argsort(v)[: max(starts, 1)]
    if len(seeds):
        best = np.unique(np.concatenate([np.arange(len(seeds)), best]))

    def fg(x):
        val, grad = objective(x[None, :], grad=True)
        return float(val[0]), grad[0]

    pts, vals = _ascend(fg, Q[best], lo, hi)
    i = int(np.argmin(vals))
    return pts[i], float(vals[i])


def alpha_objective(enc: HessianEnclosure):
    """-||H(q)||_2 (to minimise) and its gradient -sign(lambda) x^T dH/dq x."""
    def obj(Q, grad=False):
        val, sign, x = _norms(enc.hessians(Q))
        if not grad:
            return -val
        return -val, -sign[:, None] * enc.quad_grad(Q, x)
    return obj


def structured_seeds(enc: HessianEnclosure, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """q with every phi_m + beta_m = 0 (all w_m = +R_m) or = pi (all w_m = -R_m), each q_i
    wrapped to within pi of the box centre (then clipped to the box by the caller)."""
    offset = getattr(enc, "offset", None)
    if offset is None:
        return np.empty((0, len(lo)))
    centre = 0.5 * (lo + hi)
    out = []
    for shift in (0.0, math.pi):
        s = shift - (0.5 * offset.lo + 0.5 * offset.hi)           # q_1 + ... + q_m
        q = np.diff(np.concatenate([[0.0], s]))
        out.append(centre + np.mod(q - centre + math.pi, 2 * math.pi) - math.pi)
    return np.array(out)


# --------------------------------------------------------------------- branch and bound (upper)


def _branch_and_bound(bound_fn, below_fn, value_fn, lo, hi, scores, best, best_q, level, stop, *,
                      tol, max_boxes, max_seconds, batch, t0, progress, rng, probes=16):
    """Branch and bound *maximising* value_fn over the box [lo, hi].

    bound_fn(L, U) -> rigorous upper bounds (tight, costly); below_fn(L, U, c) -> True where
    sup <= c is certified (one cheap test). The root gets bound_fn; after that every box is
    bisected (breadth first, along the largest of scores(L, U)) and each child is tested against
    the current level(best): certified children are closed at that level, the others stay open.
    The midpoints of up to ``probes`` open children per round (seeded draw) are evaluated to
    raise best. Open and closed boxes always cover the whole box, so
    upper = max(levels of closed boxes, bounds of open boxes) is rigorous however the run ends;
    open boxes left by a budget are bounded by tests at rising levels, then by the root bound.
    Returns (upper, best, best_q, boxes, exhausted).
    """
    L, U = lo[None, :].copy(), hi[None, :].copy()
    root = float(bound_fn(L, U)[0])
    boxes, closed_max, exhausted = 1, -math.inf, False
    if root <= level(best):
        closed_max, L, U = root, L[:0], U[:0]
    while len(L):
        if stop(best):
            break
        if boxes >= max_boxes or time.perf_counter() - t0 >= max_seconds:
            exhausted = True
            break
        k = min(batch, len(L))
        pl, ph, L, U = L[:k], U[:k], L[k:], U[k:]
        dim = np.argmax(scores(pl, ph), axis=1)
        r = np.arange(k)
        cut = 0.5 * pl[r, dim] + 0.5 * ph[r, dim]
        h1, l2 = ph.copy(), pl.copy()
        h1[r, dim], l2[r, dim] = cut, cut
        cl, ch = np.vstack([pl, l2]), np.vstack([h1, ph])
        c = level(best)
        ok = below_fn(cl, ch, c)
        boxes += 2 * k
        if ok.any():
            closed_max = max(closed_max, c)
        cl, ch = cl[~ok], ch[~ok]
        if len(cl):
            pick = rng.choice(len(cl), size=min(probes, len(cl)), replace=False)
            mids = 0.5 * cl[pick] + 0.5 * ch[pick]
            vals = value_fn(mids)
            i = int(np.argmax(vals))
            if vals[i] > best:
                best, best_q = float(vals[i]), mids[i].copy()
        L, U = np.vstack([L, cl]), np.vstack([U, ch])
        if progress is not None:
            progress(boxes, best, len(L))
    upper = closed_max
    if len(L):                                   # budget or early stop: bound the open boxes too
        upper = max(upper, _open_boxes_bound(bound_fn, L, U, root))
    return upper, best, best_q, boxes, exhausted


def _open_boxes_bound(bound_fn, L: np.ndarray, U: np.ndarray, root: float, group: int = 16) -> float:
    """A rigorous bound of the sup over boxes left open: consecutive open boxes (breadth-first
    order keeps relatives together) are merged into their hull, ``group`` at a time, and each
    hull gets the tight bound_fn; never worse than the root's bound."""
    k = -(-len(L) // group)
    pad = k * group - len(L)
    Lp = np.vstack([L, np.repeat(L[-1:], pad, axis=0)]).reshape(k, group, -1).min(axis=1)
    Up = np.vstack([U, np.repeat(U[-1:], pad, axis=0)]).reshape(k, group, -1).max(axis=1)
    bounds = np.concatenate([bound_fn(Lp[i:i + 4096], Up[i:i + 4096]) for i in range(0, k, 4096)])
    return min(root, float(bounds.max()))


def alpha_bound(d: Derivation, box: str | np.ndarray = "limits", *, tol: float = DEFAULTS["tol"],
                method: str = "auto", samples: int = DEFAULTS["samples"], starts: int = DEFAULTS["starts"],
                max_boxes: int = DEFAULTS["max_boxes"], max_seconds: float = DEFAULTS["max_seconds"],
                seed: int = DEFAULTS["seed"], batch: int | None = DEFAULTS["batch"],
                progress: Progress | None = None, enclosure: HessianEnclosure | None = None) -> AlphaBound:
    """Certify alpha = sup_{q in box} ||d tau_g/dq (q)||_2 to ``upper / lower <= 1 + tol``.

    d : the mode's derivation.  box : "limits", "torus" or an (n, 2) array.
    method : "auto" (structured for planar chains, else general), "structured" or "general".
    samples, starts : random samples and local ascents for the lower bound (seeded by ``seed``).
    max_boxes, max_seconds : branch-and-bound budget; when exhausted, ``upper`` is still rigorous.
    batch : boxes bisected per round (default: about 2^18 / n^2, between 256 and 8192).
    progress : called as progress(boxes, lower, open boxes) after each round of boxes.
    enclosure : the Hessian enclosure to use instead of ``method``'s (one over a parameter box,
    :mod:`hybridwalk.bounds.parametric`, brings its own objective ``norm_objective``).

    >>> from hybridwalk.model.chain import load_model
    >>> from hybridwalk.derivation.symbolic import derive
    >>> r = alpha_bound(derive(load_model("chain2"), "ss"), box="torus")
    >>> exact = 9.81 * (3 + 2 + (9 + 4) ** 0.5) / 2                # g (A1 + 2 A2 + sqrt(A1^2 + 4 A2^2)) / 2
    >>> bool(r.lower <= exact <= r.upper), r.gap <= 1e-3, r.method
    (True, True, 'interval-bnb/structured')
    """
    _check_options(tol, max_boxes, max_seconds)
    check_search(samples, starts)
    t0 = time.perf_counter()
    name, b = box_bounds(d, box)
    lo, hi = b[:, 0], b[:, 1]
    enc = enclosure or enclosure_for(d, method)
    obj = getattr(enc, "norm_objective", None) or alpha_objective(enc)
    rng = np.random.default_rng(seed)
    q0, v0 = local_search(obj, enc, lo, hi, structured_seeds(enc, lo, hi), samples, starts, rng)
    upper, best, best_q, boxes, exhausted = _branch_and_bound(
        lambda L, U: enc.norm_upper(L, U)[0], enc.norm_below, lambda Q: -obj(Q), lo, hi, enc.split_scores,
        -v0, q0, lambda v: v * (1.0 + tol * (1.0 - 1e-9)), lambda v: False, tol=tol, max_boxes=max_boxes,
        max_seconds=max_seconds, batch=_batch(batch, d.n), t0=t0, progress=progress, rng=rng)
    if best > -v0:                                   # branch and bound found a better point: polish
        q1, v1 = local_search(obj, enc, lo, hi, best_q[None, :], 0, 0, rng)
        best_q = q1 if -v1 > best else best_q
    witness = np.clip(best_q, lo, hi)
    lower = float(-obj(witness[None, :])[0])
    gap = upper / lower - 1.0
    status = "budget_exhausted" if exhausted else "converged"
    seconds = time.perf_counter() - t0
    if exhausted:
        message = (f"budget exhausted after {boxes} boxes, {seconds:.2f} s: "
                   f"upper/lower = {upper / lower:.6f} > 1 + {tol:g}")
    else:
        message = f"upper/lower = {upper / lower:.6f} <= 1 + {tol:g}"
    return AlphaBound(model=d.model_name, mode=d.mode.name, box=name, box_bounds=b, lower=lower,
                      upper=float(upper), witness=witness, method=f"interval-bnb/{enc.name}", tol=float(tol),
                      gap=float(gap), status=status, message=message, boxes_processed=boxes, seconds=seconds)


def _rayleigh_refutes(A, x: np.ndarray, c: float) -> bool:
    """True if x^T (A - c I) x < 0 for every symmetric matrix in the interval matrix A (n x n),
    evaluated in interval arithmetic."""
    from hybridwalk.bounds.interval import Interval

    n = len(x)
    total = Interval.of(0.0)
    for i in range(n):
        for j in range(n):
            aij = Interval(np.asarray(A.lo[i, j]), np.asarray(A.hi[i, j])) - (c if i == j else 0.0)
            total = total + aij * float(x[i]) * float(x[j])
    return bool(total.hi < 0.0)


def certify_min_eigenvalue(d: Derivation, T, *, c: float = 0.0, box: str | np.ndarray = "limits",
                           tol: float = DEFAULTS["eig_tol"], method: str = "auto",
                           samples: int = DEFAULTS["samples"], starts: int = DEFAULTS["starts"],
                           max_boxes: int = DEFAULTS["max_boxes"], max_seconds: float = DEFAULTS["max_seconds"],
                           seed: int = DEFAULTS["seed"], batch: int | None = DEFAULTS["batch"],
                           progress: Progress | None = None, enclosure: HessianEnclosure | None = None
                           ) -> EigenCertificate:
    """Certify lambda_min(T - blkdiag(d tau_g/dq (q), 0)) >= c for every q in the box.

    This is condition (a') of docs/design.md §4 with T = T_S or T_D (paper §III.B). T : constant
    symmetric (N, N) matrix, N >= n, its floats taken exactly. The minimum is bracketed,
    ``lower <= min_q lambda_min <= upper``, until lower >= c and upper - lower <= tol * |upper|
    (lower rigorous, upper attained at ``witness``; default tol 1e-2: the bracket of a margin);
    other arguments as in :func:`alpha_bound` (an ``enclosure`` over a parameter box gives, at q,
    its Loewner-largest d tau_g/dq, the worst case of this claim).

    >>> from hybridwalk.model.chain import load_model
    >>> from hybridwalk.derivation.symbolic import derive
    >>> T = np.array([[400.0, -400.0], [-400.0, 700.0]])        # [[P, -P], [-P, V K1 + P]]
    >>> r = certify_min_eigenvalue(derive(load_model("pendulum1"), "ss"), T, c=0.0, box="torus")
    >>> exact = np.linalg.eigvalsh(T - np.diag([4.905, 0.0]))[0]  # d tau_g/dq = 4.905 cos q <= 4.905
    >>> r.verdict, r.status, bool(r.lower <= exact <= r.upper), bool(r.upper - r.lower <= 1e-2 * r.upper)
    ('certified', 'converged', True, True)
    """
    _check_options(tol, max_boxes, max_seconds)
    check_search(samples, starts)
    t0 = time.perf_counter()
    T = np.asarray(T, dtype=float)
    if T.ndim != 2 or T.shape[0] != T.shape[1] or T.shape[0] < d.n or not np.all(np.isfinite(T)) \
            or not np.array_equal(T, T.T):
        raise OptionError(f"T must be a finite symmetric (N, N) matrix with N >= {d.n}, got shape {T.shape}")
    name, b = box_bounds(d, box)
    lo, hi = b[:, 0], b[:, 1]
    enc = enclosure or enclosure_for(d, method)
    n = d.n

    def obj(Q, grad=False):                          # lambda_min(T - blkdiag(H(q), 0)), minimised
        A = np.broadcast_to(T, (len(Q),) + T.shape).copy()
        A[:, :n, :n] -= enc.hessians(Q)
        lam, V = np.linalg.eigh(A)
        if not grad:
            return lam[:, 0]
        return lam[:, 0], -enc.quad_grad(Q, V[:, :n, 0])

    rng = np.random.default_rng(seed)
    q0, v0 = local_search(obj, enc, lo, hi, structured_seeds(enc, lo, hi)[:1], samples, starts, rng)
    scale = max(float(np.abs(T).max()) * 1e-12, 1e-300)
    neg_lower, best, best_q, boxes, exhausted = _branch_and_bound(
        lambda L, U: -enc.eig_lower(T, L, U)[0], lambda L, U, v: enc.eig_above(T, L, U, -v),
        lambda Q: -obj(Q), lo, hi, enc.split_scores, -v0, q0,
        lambda v: min(-c, v + tol * (1.0 - 1e-9) * max(abs(v), scale)), lambda v: -v < c, tol=tol,
        max_boxes=max_boxes, max_seconds=max_seconds, batch=_batch(batch, d.n), t0=t0, progress=progress, rng=rng)
    witness = np.clip(best_q, lo, hi)
    upper = float(obj(witness[None, :])[0])
    lower = -neg_lower
    if upper < c:
        A = enc.interval_hessians(witness[None, :], witness[None, :])
        from hybridwalk.bounds.interval import Interval

        Aq = Interval(np.array(T), np.array(T))
        D = Interval.of(T[:n, :n]) - A[0]
        Aq.lo[:n, :n], Aq.hi[:n, :n] = D.lo, D.hi
        x = np.linalg.eigh((Aq.lo + Aq.hi) / 2)[1][:, 0]
        refuted = _rayleigh_refutes(Aq, x, c)
        verdict: Verdict = "refuted" if refuted else "not_found"
        message = (f"lambda_min = {upper:.6g} < c = {c:g} at the witness" + ("" if refuted else
                   " in floating point, but not confirmed in interval arithmetic"))
    elif exhausted:
        verdict, message = "budget_exhausted", (f"budget exhausted after {boxes} boxes: "
                                                f"{lower:.6g} <= min lambda_min <= {upper:.6g}, c = {c:g}")
    else:
        verdict, message = "certified", f"min lambda_min in [{lower:.6g}, {upper:.6g}] >= c = {c:g}"
    return EigenCertificate(model=d.model_name, mode=d.mode.name, box=name, box_bounds=b, c=float(c),
                            lower=float(lower), upper=upper, margin=float(lower - c), witness=witness,
                            method=f"interval-bnb/{enc.name}", tol=float(tol), verdict=verdict,
                            status="budget_exhausted" if exhausted else "converged", message=message,
                            boxes_processed=boxes, seconds=time.perf_counter() - t0)
