"""Stage 4, the per-mode certificates: the paper's Theorems 1 and 2, one mode at a time.

* :mod:`hybridwalk.per_mode.theorems`: T_S, T_D, R, gamma, gamma_0 and the theorems' margins;
* :mod:`hybridwalk.per_mode.regulation`: each mode's closed loop, its equilibrium and simulated
  regulation (numerical confirmation);
* :mod:`hybridwalk.per_mode.modes`: the per-mode section of certificate.json (alpha, (a), (a'), (b));
* :mod:`hybridwalk.per_mode.worker`: that section computed in a second process (``hybridwalk certify``
  on two cores).
"""
