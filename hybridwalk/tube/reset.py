"""A switch between two funnels (issue 14): the reset map in the funnels' coordinates and a
rigorous check that the image of one funnel's ellipsoid lies in the other's.

**The reset.** A switch keeps the physical state (:func:`hybridwalk.model.modes.reset_maps`:
x_b = G x_a with G = Phi_b^+ Phi_a, on entering DS the legs' average, their difference and its
rates lost: the paper's reset, and the chain plant's). In the funnels' deflection coordinates
y = (q, theta - S q, q', theta' - S q') (:func:`hybridwalk.tube.closed_loop.to_deflections`) it is
the linear map :func:`deflection_reset`, R_y = D_b G D_a^-1; its entries are sums of products of
0, +-1 and +-1/2, so the float matrix is exact.

**The containment** (:func:`image_inside`). With z_a = T_a^-1 (y_a - y_a,nom) in the source
funnel's ellipsoid z_a^T S_a z_a <= rho_a^2 and z_b = T_b^-1 (R_y y_a - y_b,nom) = c + M z_a,
c = T_b^-1 (R_y y_a,nom - y_b,nom) and M = T_b^-1 R_y T_a (both enclosed), the image lies in
z_b^T S_b z_b <= rho_b^2 when

    sqrt(nu_b) (||U_b c||_2 + ||U_b M W_a||_2 rho_a / sqrt(mu_a)) <= rho_b,

for any float matrices U_b and W_a (invertible): z_a = W_a v with v^T (W_a^T S_a W_a) v >= mu_a
|v|^2 (so |v| <= rho_a / sqrt(mu_a)), and z_b^T S_b z_b = u^T (U_b^-T S_b U_b^-1) u <= nu_b |u|^2
with u = U_b z_b; U_b and W_a are the Cholesky factor of S_b and the inverse of S_a's (so that
both middle matrices are near the identity and mu_a, nu_b near 1), U_b^-1 enclosed
(:func:`hybridwalk.bounds.linear.solve_enclosure`), mu_a and nu_b by Weyl's bound on the
enclosed matrices (:func:`hybridwalk.bounds.spectral.lambda_max_upper`), every product and norm
rounded outward. The returned ratio is the left side over rho_b: at most 1 proves the image
inside.
"""

from __future__ import annotations

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.linear import solve_enclosure
from hybridwalk.bounds.spectral import lambda_max_upper, lambda_min_lower, matmul
from hybridwalk.model.modes import reset_maps
from hybridwalk.tube.closed_loop import from_deflections, to_deflections

__all__ = ["deflection_reset", "image_inside", "norm_upper"]


def deflection_reset(model, source: str, target: str) -> np.ndarray:
    """R_y (dim_target, dim_source): y_target = R_y y_source for the switch source -> target in
    the deflection coordinates (module docstring; exact)."""
    G = reset_maps(model, ((source, target),))[(source, target)]
    S_a, S_b = (np.asarray(model.mode(m).S, float) for m in (source, target))
    x_b = from_deflections(np.eye(G.shape[1]), S_a) @ G.T             # row i: the target x of e_i
    return to_deflections(x_b, S_b).T


def norm_upper(v: Interval) -> float:
    """An upper bound of ||v||_2 over the vectors of the interval vector v (n,)."""
    m = v.mag()
    return float(up(np.sqrt(up(np.sum(up(m * m)) * (1.0 + len(m) * 2.0 ** -52)))))


def image_inside(S_a: np.ndarray, rho_a: float, c: Interval, M: Interval, S_b: np.ndarray, rho_b: float) -> float:
    """The ratio of the module docstring (rigorous, rounded up): at most 1 when every c + M z with
    z^T S_a z <= rho_a^2 (c and M any members of the enclosures) satisfies w^T S_b w <= rho_b^2;
    inf when a factorisation fails or a bound is not finite."""
    try:
        W_a = np.linalg.inv(np.linalg.cholesky(S_a).T)                 # W_a^T S_a W_a ~ I
        U_b = np.linalg.cholesky(S_b).T                                  # U_b^-T S_b U_b^-1 ~ I
    except np.linalg.LinAlgError:
        return float("inf")
    n_b = len(S_b)
    mu_a = float(lambda_min_lower(matmul(matmul(W_a.T, S_a), W_a)))
    Ui = solve_enclosure(Interval.of(U_b[None]), Interval.of(np.eye(n_b)[None]))[0]
    nu_b = float(lambda_max_upper(matmul(matmul(Interval(Ui.lo.T, Ui.hi.T), S_b), Ui)))
    if not (mu_a > 0 and np.isfinite(nu_b) and rho_b > 0):
        return float("inf")
    A = matmul(matmul(U_b, M), W_a)
    norm_A = float(up(np.sqrt(up(lambda_max_upper(matmul(Interval(A.lo.T, A.hi.T), A))))))
    reach = up(norm_upper(matmul(U_b, c[:, None])[:, 0]) + up(norm_A * up(rho_a / down(np.sqrt(down(mu_a))))))
    return float(up(up(np.sqrt(up(nu_b)) * reach) / down(rho_b)))
