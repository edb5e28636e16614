"""The one vocabulary of verdicts every analysis result uses (its ``verdict`` field).

======================  ==================================================================
``certified``           proved: the solver's or the search's answer passed the independent
                        check, including the exact (rational / arb-ball) one
``numerical``           the float check passed, the exact check was not run (``--no-exact``):
                        evidence, not a proof
``refuted``             proved false: a witness (a point, a dual certificate) shows the claim
                        cannot hold
``not_found``           no certificate was found and none is claimed not to exist (an
                        infeasible or undecided search, an open gap between bounds)
``check_failed``        the solver returned an answer, the independent check rejected it
``solver_error``        every solver failed (numerical error, no answer)
``budget_exhausted``    a search stopped at its box, time or evaluation budget
``not_run``             not attempted (option off, not applicable to this model)
======================  ==================================================================

Only ``certified`` (and ``refuted``, for the negation) is a proof; everything else is an honest
"not proved", with the reason in the result's ``message``.
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = ["Verdict", "VERDICTS", "PROVED", "HOLDS", "check_verdict"]

Verdict = Literal["certified", "numerical", "refuted", "not_found", "check_failed", "solver_error",
                  "budget_exhausted", "not_run"]

#: Every verdict, in the order of the table above.
VERDICTS: tuple[str, ...] = get_args(Verdict)

#: The verdicts that are proofs (of the claim, of its negation).
PROVED: frozenset[str] = frozenset({"certified", "refuted"})

#: The verdicts under which a claim holds: proved, or float evidence only (``numerical``).
HOLDS: frozenset[str] = frozenset({"certified", "numerical"})


def check_verdict(value: str) -> Verdict:
    """``value`` if it is one of :data:`VERDICTS`, else ValueError (a typo is never a verdict).

    >>> check_verdict("certified")
    'certified'
    >>> check_verdict("not certified")
    Traceback (most recent call last):
    ...
    ValueError: 'not certified' is not a verdict; one of certified, numerical, refuted, not_found, check_failed, solver_error, budget_exhausted, not_run
    """
    if value not in VERDICTS:
        raise ValueError(f"{value!r} is not a verdict; one of {', '.join(VERDICTS)}")
    return value  # type: ignore[return-value]
