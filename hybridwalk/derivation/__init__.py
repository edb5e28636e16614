"""Stage 2, the derivation: the model's mechanics with sympy, turned into CasADi functions and C.

* :mod:`hybridwalk.derivation.symbolic`: U_g, tau_g, d tau_g/dq, M(q), C(q, dq) per mode (sympy);
* :mod:`hybridwalk.derivation.laws`: the control laws and compliant dynamics (CasADi expressions);
* :mod:`hybridwalk.derivation.codegen`: CasADi functions, C sources, ``manifest.json``, ``derivation.md``;
* :mod:`hybridwalk.derivation.layout`: the names and format of the generated files (no sympy), what
  the walk stage loads.

This package's ``__init__`` imports nothing, so ``hybridwalk.derivation.layout`` loads without sympy.
"""
