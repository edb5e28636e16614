"""Stage 5, the switched certificates: DS, LSS and RSS certified together.

* :mod:`hybridwalk.switched.error_dynamics`: each mode's error dynamics as a linear system or a
  gravity LDI, resets between mode coordinates, the mirror symmetry;
* :mod:`hybridwalk.switched.lmi`: common / multiple Lyapunov functions, dwell times, the dual
  certificate of infeasibility, invariant ellipsoids (cvxpy + Clarabel);
* :mod:`hybridwalk.switched.check`: the independent re-check of every returned matrix (float, arb, fmpq);
* :mod:`hybridwalk.switched.peak`, :mod:`hybridwalk.switched.tracking`: tracking bounds;
* :mod:`hybridwalk.switched.error_bounds`: the tracking part of the certificate (per-mode bounds,
  equilibrium jumps, across switches);
* :mod:`hybridwalk.switched.results`: the typed pieces of the certificate (common functions, each
  mode's LDI, robust dwell, the comparison with the walk, compared gains), verdicts and records;
* :mod:`hybridwalk.switched.records`: solver results and error dynamics as plain data;
* :mod:`hybridwalk.switched.certificate`: the orchestration, :func:`certify_switched`, whose
  ``to_record()`` is the ``switched`` section of certificate.json.
"""
