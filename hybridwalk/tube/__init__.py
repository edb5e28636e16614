"""Stage 7, certified tubes around a nominal trajectory (issue 14): x' = f(t, x) along a nominal
x_nom(t), over time windows, with the deviation d = x - x_nom(t) kept in a certified ellipsoid.

* :mod:`hybridwalk.tube.nominal`: the systems the tube is about (:class:`~hybridwalk.tube.nominal.IntervalSystem`,
  evaluated on floats or on intervals) and the nominal trajectory (a cubic Hermite spline);
* :mod:`hybridwalk.tube.enclosure`: rigorous enclosures of the deviation dynamics over each
  window's box, d' in {A d + w : A in [A_c - A_r, A_c + A_r], w in [w_c - w_r, w_c + w_r]};
* :mod:`hybridwalk.tube.blocks`: the matrix inequalities of the tube (one formula for the search
  and the check);
* :mod:`hybridwalk.tube.check`: the independent re-check (float, then ball arithmetic);
* :mod:`hybridwalk.tube.design`: the SDP (cvxpy + Clarabel) that finds the clock-dependent
  Lyapunov matrices P_k, and the result :class:`~hybridwalk.tube.design.Tube`;
* :mod:`hybridwalk.tube.closed_loop`: one mode of a robot in closed loop with the paper's
  controller along a reference, on floats and rigorously on boxes (CasADi programs replayed on
  intervals, preconditioned solves with the mass matrix);
* :mod:`hybridwalk.tube.funnel`: the funnel of a Lyapunov-DE metric along a nominal, checked
  window by window with outward rounding (no SDP: the design is floats, the check decides);
* :mod:`hybridwalk.tube.defect`: the nominal's defect over each window (Taylor's theorem, second
  order in the sub-interval);
* :mod:`hybridwalk.tube.metric`: the metric design, the backward Lyapunov differential equation
  (with jumps at the samples of a sampled law);
* :mod:`hybridwalk.tube.sampled`: the controller's 1 kHz sampling (the voltage held between
  samples): the held nominal, the state augmented by the held sample, the reset factors.

What a certified tube proves is stated in :mod:`hybridwalk.tube.design`: it is about the system
the enclosures were computed for, over the stated windows, and nothing else.
"""
