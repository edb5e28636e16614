"""Stage 5, the switched certificates: DS, LSS and RSS certified together.

* :mod:`hybridwalk.switched.error_dynamics`: each mode's error dynamics as a linear system or a
  gravity LDI, resets between mode coordinates, the mirror symmetry;
* :mod:`hybridwalk.switched.lmi`: common / multiple Lyapunov functions, dwell times, the dual
  certificate of infeasibility, invariant ellipsoids (cvxpy + Clarabel);
* :mod:`hybridwalk.switched.check`: the independent re-check of every returned matrix (float, arb, fmpq);
* :mod:`hybridwalk.switched.peak`, :mod:`hybridwalk.switched.tracking`: tracking bounds;
* :mod:`hybridwalk.switched.certificate`: the ``switched`` section of certificate.json.
"""
