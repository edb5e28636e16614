"""Stage 3, rigorous bounds: interval arithmetic with outward rounding and what is built on it.

* :mod:`hybridwalk.bounds.interval`: vectorised intervals, the sympy-tree evaluator;
* :mod:`hybridwalk.bounds.spectral`: rigorous eigenvalue and norm bounds of (interval) matrices;
* :mod:`hybridwalk.bounds.enclosure`: enclosures of the gravity Hessian d tau_g/dq over boxes;
* :mod:`hybridwalk.bounds.exact`: exact rational (fmpq) and arb-ball positive-definiteness checks;
* :mod:`hybridwalk.bounds.alpha`: alpha = sup ||d tau_g/dq||_2 by branch and bound (paper eq. (6)).
"""
