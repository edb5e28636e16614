"""Stage 5, the switched certificates: DS, LSS and RSS certified together.

* :mod:`hybridwalk.switched.error_dynamics`: each mode's error dynamics as a linear system or a
  gravity LDI, resets between mode coordinates, the mirror symmetry;
* :mod:`hybridwalk.switched.systems`: switched systems with resets, uncertainty, embeddings, symmetry;
* :mod:`hybridwalk.switched.blocks`: the matrix inequalities of the certificates (one formula for
  search and check);
* :mod:`hybridwalk.switched.sdp`: the SDP layer (cvxpy + Clarabel / SCS): solving, the solver
  fallback, balancing, unknowns;
* :mod:`hybridwalk.switched.lyapunov`: common and mode-wise Lyapunov functions;
* :mod:`hybridwalk.switched.dual`: the dual certificate that no common function exists;
* :mod:`hybridwalk.switched.dwell`: dwell times (Geromel-Colaneri, robust piecewise-linear);
* :mod:`hybridwalk.switched.ellipsoid`: invariant ellipsoids under a bounded input;
* :mod:`hybridwalk.switched.check`, :mod:`hybridwalk.switched.dual_check`: the independent
  re-check of every returned matrix (float, fmpq, arb; no cvxpy);
* :mod:`hybridwalk.switched.peak`, :mod:`hybridwalk.switched.tracking`: tracking bounds;
* :mod:`hybridwalk.switched.error_bounds`: the tracking part of the certificate (per-mode bounds,
  equilibrium jumps, across switches);
* :mod:`hybridwalk.switched.results`: the typed pieces of the certificate (common functions, each
  mode's LDI, robust dwell, the comparison with the walk, compared gains), verdicts and records;
* :mod:`hybridwalk.switched.records`: solver results and error dynamics as plain data;
* :mod:`hybridwalk.switched.certificate`: the orchestration, :func:`certify_switched`, whose
  ``to_record()`` is the ``switched`` section of certificate.json.
"""
