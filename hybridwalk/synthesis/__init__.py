"""Stage 6, gain synthesis within the certificates' conditions.

* :mod:`hybridwalk.synthesis.tuning`: per-mode gains (``hybridwalk tune``);
* :mod:`hybridwalk.synthesis.switched`: gains retuned for the switched certificate (``tune --switched``).
"""
