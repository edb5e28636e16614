"""alpha over the joint box x a parameter box (issue 15 item 3), certified.

    alpha_P(box) = sup_{q in box, p in P} ||d tau_g/dq (q; p)||_2

over the parameter box P of a mode (:class:`hybridwalk.model.parameter_box.ModeBox`: intervals
of the links' masses, COMs and lengths; the inertias, drives and N do not enter tau_g; gravity
is the model's). The structured form of :mod:`hybridwalk.bounds.enclosure` carries over: with
phi_m = c_m + q_1 + ... + q_m,

    d tau_g/dq = H(w) = sum_m w_m v_m v_m^T,   w_m = g (A_m cos phi_m - B_m sin phi_m)
                                                    = R_m cos(phi_m + beta_m),
    A_m = m_m a_m + (sum_{k > m} m_k) l_m,   B_m = m_m b_m        (a along, b across the link),

linear in the masses and the mass moments m_k a_k, m_k b_k. The parameters enter only through
(R_m, beta_m), so the box is enclosed once, per link, in those two numbers:

* A_m and B_m over P: interval arithmetic with outward rounding (:class:`Interval`); each
  parameter appears once in each of A_m, B_m, so each is enclosed to its exact range.
* R_m = g hypot(A_m, B_m): its largest value at the corner of the (A_m, B_m) box farthest from
  the origin, its smallest the distance from the origin to that box (0 when the box holds it).
* beta_m = atan2(B_m, A_m): **monotonicity used** -- when the (A_m, B_m) box avoids the closed
  half-line {A <= 0, B = 0} (it does when A_lo > 0, B_lo > 0 or B_hi < 0), atan2 is continuous on
  it and each of its level sets is a ray from the origin, which meets the box in a segment, so
  atan2 is quasi-linear there (its sub- and super-level sets are the box cut by a half-plane,
  convex); a quasi-linear continuous function on a box takes its extremes at the vertices, so
  beta_m ranges between the smallest and largest atan2 of the four corners (each computed in
  arb ball arithmetic, 128 bits, and rounded outward). Otherwise beta_m in [-pi, pi].

This encloses {(R_m(p), beta_m(p)) : p in P} in the product of intervals [R_m] x [beta_m], a
*relaxation*: it forgets that one mass enters several A_m and that R_m, beta_m move together.
:class:`BoxChainHessian` is :class:`ChainHessian` with those intervals; its rigorous side (the
vertex form (*), the mean-value form) is the same code, so ``upper`` bounds alpha over the
relaxation, hence over P. Its float side maximises over the relaxation at each q: with
H(w) Loewner-monotone in w, sup over the relaxation at q of ||H|| is
max(lambda_max(H(w_hi(q))), lambda_max(-H(w_lo(q)))), w_hi,m(q) (w_lo,m(q)) the largest
(smallest) R cos(phi_m + beta) over R in [R_m], beta in [beta_m] (closed form), so the branch and
bound converges (upper / lower <= 1 + tol, ``lower`` attained by the relaxation). Beside it,
``sampled_lower`` is attained by a *point* of P (seeded samples and the corners where every
mass, COM and length is at its lower or at its upper end; each sample's lower bound of
:func:`hybridwalk.bounds.alpha.alpha_bound`'s search): alpha_P lies in [sampled_lower, upper],
and the width of that bracket is the price of the relaxation (and of the sampling).

With a degenerate box (lo = hi) the intervals are the nominal ones widened by a few ulps:
``upper`` is the nominal alpha to the branch-and-bound tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from flint import arb, ctx

from hybridwalk.bounds.alpha import (DEFAULTS, AlphaBound, alpha_bound, alpha_objective, box_bounds, check_search,
                                     local_search, structured_seeds)
from hybridwalk.bounds.enclosure import ChainHessian, arb_to_interval, exact_arb
from hybridwalk.bounds.interval import Interval
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.errors import OptionError
from hybridwalk.model.chain import Mode
from hybridwalk.model.parameter_box import ModeBox

__all__ = ["GRAVITY_FIELDS", "moment_boxes", "BoxChainHessian", "ParametricAlpha", "alpha_over_box",
           "parameter_samples", "sampled_alpha", "PointHessian"]

#: The link values that enter tau_g (and so alpha).
GRAVITY_FIELDS = ("mass", "com_along", "com_across", "length")
_PI_UP = float(np.nextafter(math.pi, math.inf))


def moment_boxes(box: ModeBox) -> tuple[Interval, Interval]:
    """Enclosures of A_m = m_m a_m + (sum_{k>m} m_k) l_m and B_m = m_m b_m over the box, shape (n,)."""
    lo, hi = box.lo.links, box.hi.links
    iv = [{f: Interval.of(np.array([getattr(lo[i], f)]), np.array([getattr(hi[i], f)])) for f in GRAVITY_FIELDS}
          for i in range(len(lo))]
    A, B = [], []
    for m, link in enumerate(iv):
        outboard = Interval.of(np.zeros(1))
        for k in range(m + 1, len(iv)):
            outboard = outboard + iv[k]["mass"]
        a = link["mass"] * link["com_along"] + outboard * link["length"]
        b = link["mass"] * link["com_across"]
        A.append((a.lo[0], a.hi[0]))
        B.append((b.lo[0], b.hi[0]))
    (alo, ahi), (blo, bhi) = np.array(A).T, np.array(B).T
    return Interval(alo, ahi), Interval(blo, bhi)


def _polar_boxes(A: Interval, B: Interval, g: float) -> tuple[Interval, Interval]:
    """[R_m] and [beta_m] enclosing g hypot(A, B) and atan2(B, A) over the (A_m, B_m) boxes
    (module docstring: R from the nearest and farthest points, beta from the corners)."""
    near = lambda x: np.where((x.lo <= 0) & (x.hi >= 0), 0.0, np.minimum(np.abs(x.lo), np.abs(x.hi)))
    far = lambda x: np.maximum(np.abs(x.lo), np.abs(x.hi))
    gi = Interval.of(np.full(len(A.lo), g))
    r_lo = (gi * (Interval.of(near(A)).square() + Interval.of(near(B)).square()).sqrt()).lo
    r_hi = (gi * (Interval.of(far(A)).square() + Interval.of(far(B)).square()).sqrt()).hi
    b_lo, b_hi = [], []
    old = ctx.prec
    ctx.prec = 128
    try:
        for m in range(len(A.lo)):
            if A.lo[m] > 0 or B.lo[m] > 0 or B.hi[m] < 0:
                ends = [arb_to_interval(arb.atan2(exact_arb(b), exact_arb(a)))
                        for a in (A.lo[m], A.hi[m]) for b in (B.lo[m], B.hi[m])]
                b_lo.append(min(e[0] for e in ends))
                b_hi.append(max(e[1] for e in ends))
            else:
                b_lo.append(-_PI_UP)
                b_hi.append(_PI_UP)
    finally:
        ctx.prec = old
    return Interval.of(np.maximum(r_lo, 0.0), r_hi), Interval(np.array(b_lo), np.array(b_hi))


class BoxChainHessian(ChainHessian):
    """:class:`ChainHessian` over joint box x parameter box (module docstring): R_m and the
    offsets c_m + beta_m are intervals covering the parameter box. ``hessians`` gives, at each q,
    the Loewner-largest H(w_hi(q)) of the relaxation (the worst case of (a')); ``norm_objective``
    is the relaxation's sup of ||H|| at q, for :func:`hybridwalk.bounds.alpha.alpha_bound`.

    >>> from hybridwalk.model.chain import load_model
    >>> from hybridwalk.model.parameter_box import mode_box
    >>> from hybridwalk.derivation.symbolic import derive
    >>> model = load_model("pendulum1")
    >>> h = BoxChainHessian(derive(model, "ss"), mode_box(model, "ss"))       # a point box
    >>> float(h.R.lo[0]) <= 4.905 <= float(h.R.hi[0]), round(float(h.hessians(np.zeros((1, 1)))[0, 0, 0]), 9)
    (True, 4.905)
    """

    name = "structured-box"

    def __init__(self, d: Derivation, box: ModeBox):
        super().__init__(d)
        if [lk.name for lk in box.nominal.links] != [lk.name for lk in d.mode.links]:
            raise OptionError(f"the parameter box is for mode {box.nominal.name!r}, not {d.mode.name!r}")
        A, B = moment_boxes(box)
        self.R, beta = _polar_boxes(A, B, self.g)
        self.offset = Interval.of(self.axis) + beta
        self._sqrt_reach = np.sqrt(np.cumsum(np.asarray(self.R.hi)[::-1])[::-1])

    def taylor(self, lo: np.ndarray, hi: np.ndarray, upper: bool, R: Interval | None = None):
        """The mean-value form of :meth:`ChainHessian.taylor` with R_m one number per box where the
        sign of cos(phi_m + beta_m) is fixed on it: w_m = R_m cos u <= R_hi cos u where cos u >= 0
        and <= R_lo cos u where cos u <= 0 (the reverse for the lower form, upper=False), so the
        width of [R_m] does not enter the slope (it would make the form first order)."""
        cos = self.angle_box(lo, hi).cos()
        pos, neg = cos.lo >= 0, cos.hi <= 0
        big, small = (self.R.hi, self.R.lo) if upper else (self.R.lo, self.R.hi)
        r_lo = np.where(pos, big, np.where(neg, small, self.R.lo))
        r_hi = np.where(pos, big, np.where(neg, small, self.R.hi))
        return super().taylor(lo, hi, upper, Interval(r_lo, r_hi))

    def _extreme_w(self, q: np.ndarray, upper: bool) -> tuple[np.ndarray, np.ndarray]:
        """(w, dw/dphi) of w_hi(q) (upper) or w_lo(q): the extreme of R cos(s_m + beta) over
        R in [R_m], beta in [offset_m], s_m = q_1 + ... + q_m, and its derivative in s_m."""
        s = np.cumsum(np.asarray(q, dtype=float), axis=-1)
        u_lo, u_hi = s + self.offset.lo, s + self.offset.hi
        shift = 0.0 if upper else math.pi                     # cos peaks at 2 pi k (max) or pi + 2 pi k (min)
        inside = 2 * math.pi * np.ceil((u_lo - shift) / (2 * math.pi)) + shift <= u_hi
        c_lo, c_hi = np.cos(u_lo), np.cos(u_hi)
        take_lo = c_lo >= c_hi if upper else c_lo <= c_hi
        u = np.where(take_lo, u_lo, u_hi)
        c = np.where(inside, 1.0 if upper else -1.0, np.cos(u))
        dc = np.where(inside, 0.0, -np.sin(u))
        R = np.where((c >= 0) == upper, self.R.hi, self.R.lo)
        return R * c, R * dc

    def _matrix(self, w: np.ndarray) -> np.ndarray:
        S = np.cumsum(w[..., ::-1], axis=-1)[..., ::-1]
        return S[..., self._idx]

    def hessians(self, q: np.ndarray) -> np.ndarray:
        return self._matrix(self._extreme_w(q, True)[0])

    def quad_grad(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        return self._grad(self._extreme_w(q, True)[1], x)

    @staticmethod
    def _grad(dw: np.ndarray, x: np.ndarray) -> np.ndarray:
        t = dw * np.cumsum(x, axis=-1) ** 2
        return np.cumsum(t[..., ::-1], axis=-1)[..., ::-1]

    def norm_objective(self, Q: np.ndarray, grad: bool = False):
        """-max(lambda_max(H(w_hi)), lambda_max(-H(w_lo))) at each q (to minimise), and its gradient."""
        (wh, dwh), (wl, dwl) = self._extreme_w(Q, True), self._extreme_w(Q, False)
        lam_h, V_h = np.linalg.eigh(self._matrix(wh))
        lam_l, V_l = np.linalg.eigh(self._matrix(wl))
        top, bottom = lam_h[..., -1], -lam_l[..., 0]
        val = np.maximum(top, bottom)
        if not grad:
            return -val
        g = np.where((top >= bottom)[:, None], self._grad(dwh, V_h[..., :, -1]), -self._grad(dwl, V_l[..., :, 0]))
        return -val, -g


def parameter_samples(box: ModeBox, count: int, seed: int = 0) -> list[Mode]:
    """Points of the box: the two corners with every gravity value (mass, COM, length) at its
    lower or at its upper end, the nominal, then ``count`` seeded uniform draws."""
    if not (isinstance(count, int) and count >= 0):
        raise OptionError(f"samples must be an integer >= 0, got {count!r}")
    rng = np.random.default_rng(seed)
    out = [box.corner(**dict.fromkeys(GRAVITY_FIELDS, end)) for end in ("lo", "hi")] + [box.nominal]
    for _ in range(count):
        t = rng.uniform(size=(len(box.nominal.links), len(GRAVITY_FIELDS)))
        links = []
        for i, link in enumerate(box.nominal.links):
            vals = {f: (1 - t[i, j]) * getattr(box.lo.links[i], f) + t[i, j] * getattr(box.hi.links[i], f)
                    for j, f in enumerate(GRAVITY_FIELDS)}
            links.append(type(link)(**(vars(link) | vals)))
        out.append(type(box.nominal)(**(vars(box.nominal) | {"links": tuple(links)})))
    return out


class PointHessian(ChainHessian):
    """:class:`ChainHessian`'s float side for one point of a parameter box: the moments A_m, B_m
    of that point's links (evaluated in floats, for the attained lower bounds)."""

    def __init__(self, d: Derivation, mode: Mode):
        super().__init__(d)
        links = mode.links
        self.A = np.array([lk.mass * lk.com_along + sum(k.mass for k in links[m + 1:]) * lk.length
                           for m, lk in enumerate(links)])
        self.B = np.array([lk.mass * lk.com_across for lk in links])


def sampled_alpha(d: Derivation, mode: Mode, box: str | np.ndarray = "torus", *, samples: int = DEFAULTS["samples"],
                  starts: int = DEFAULTS["starts"], seed: int = DEFAULTS["seed"]) -> tuple[float, np.ndarray]:
    """(value, q): a lower bound of alpha for the chain ``mode`` (one point of a parameter box),
    attained at q: ||d tau_g/dq (q)||_2 after seeded sampling and local ascent (the search of
    :func:`hybridwalk.bounds.alpha.alpha_bound`), evaluated for that point's parameters."""
    check_search(samples, starts)
    _, b = box_bounds(d, box)
    enc = PointHessian(d, mode)
    obj = alpha_objective(enc)
    rng = np.random.default_rng(seed)
    q, v = local_search(obj, enc, b[:, 0], b[:, 1], structured_seeds(enc, b[:, 0], b[:, 1]), samples, starts, rng)
    return float(-obj(q[None, :])[0]), q


@dataclass(frozen=True, eq=False)
class ParametricAlpha:
    """alpha over joint box x parameter box: ``sampled_lower <= alpha_P <= bound.upper``.

    bound          : the branch and bound over the relaxation (module docstring): ``upper``
                     rigorous for the whole box, ``lower`` attained by the relaxation
    sampled_lower  : attained by a point of the parameter box (``sampled_point``, number
                     ``sampled_index`` in :func:`parameter_samples`' order), at joint angles
                     ``sampled_witness``
    samples        : parameter points tried (corners and nominal included)
    parameters     : the box, :meth:`ModeBox.to_record`
    """

    bound: AlphaBound
    sampled_lower: float
    sampled_witness: np.ndarray
    sampled_index: int
    samples: int
    parameters: dict[str, Any]
    sampled_point: Mode

    def point_values(self) -> dict[str, dict[str, float]]:
        """The sampled point's gravity values, by link: ``{link: {field: value}}``."""
        return {lk.name: {f: getattr(lk, f) for f in GRAVITY_FIELDS} for lk in self.sampled_point.links}

    @property
    def upper(self) -> float:
        return self.bound.upper

    def to_record(self) -> dict[str, Any]:
        return self.bound.to_record() | {"sampled_lower": self.sampled_lower,
                                         "sampled_witness": self.sampled_witness.tolist(),
                                         "sampled_index": self.sampled_index, "parameter_samples": self.samples,
                                         "sampled_point": self.point_values(),
                                         "relaxation": "per link [R_m] x [beta_m] (hybridwalk.bounds.parametric)"}


def alpha_over_box(d: Derivation, box: ModeBox, joints: str | np.ndarray = "torus", *, samples: int = 30,
                   search_samples: int = 1024, **options: Any) -> ParametricAlpha:
    """Certify alpha over ``joints`` x ``box``: the branch and bound of
    :func:`hybridwalk.bounds.alpha.alpha_bound` on :class:`BoxChainHessian` (``options``: its
    tol, budgets, seed), and ``samples`` parameter points (:func:`parameter_samples`) each searched
    with ``search_samples`` joint samples for the attained ``sampled_lower``.

    >>> from hybridwalk.model.chain import load_model
    >>> from hybridwalk.model.parameter_box import mode_box
    >>> from hybridwalk.derivation.symbolic import derive
    >>> model = load_model("pendulum1")
    >>> r = alpha_over_box(derive(model, "ss"), mode_box(model, "ss"), samples=0)   # a point box
    >>> bool(r.sampled_lower <= 4.905 <= r.upper <= 4.905 * (1 + 1e-3))
    True
    """
    enc = BoxChainHessian(d, box)
    bound = alpha_bound(d, joints, enclosure=enc, **options)
    seed = options.get("seed", DEFAULTS["seed"])
    best = (-math.inf, np.zeros(d.n), -1)
    points = parameter_samples(box, samples, seed)
    for i, point in enumerate(points):
        v, q = sampled_alpha(d, point, joints, samples=search_samples, starts=2, seed=seed + i)
        if v > best[0]:
            best = (v, q, i)
    return ParametricAlpha(bound, best[0], best[1], best[2], len(points), box.to_record(), points[best[2]])

