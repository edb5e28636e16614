"""The claims of a funnel along the walk (issue 14), in words: what :mod:`hybridwalk.tubes`'
records say about the ground's reaction over the funnel and about the mode of a double-support
stretch, from the funnel's window bounds (:class:`hybridwalk.tube.funnel.WindowBounds`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridwalk.tube import funnel as fu

__all__ = ["contact_words", "contact_words_ds", "dwell_words"]


def contact_words(b: fu.WindowBounds) -> str:
    """The support foot's reaction over the funnel, in words."""
    fz = float(b.normal_force.min())
    if fz <= 0:
        return (f"the support foot's normal force is not proved positive over the funnel (its lower bound is "
                f"{fz:.4g} N): the held foot is an assumption there")
    heel, toe = (float(v) for v in b.cop_margin.min(axis=0))
    if min(heel, toe) > 0:
        cop = f"its centre of pressure at least {1e3 * heel:.3g} mm from the heel and {1e3 * toe:.3g} mm from the toe"
    elif np.isfinite(min(heel, toe)):
        cop = ("its centre of pressure not proved within the sole: up to "
               + " and ".join(f"{-1e3 * v:.3g} mm beyond the {name}" for name, v in (("heel", heel), ("toe", toe)) if v <= 0)
               + ": that the held foot does not tip is an assumption there")
    else:
        cop = "its centre of pressure not bounded (the model has no foot table): that the held foot does not tip is an assumption"
    return (f"the support foot's normal force at least {fz:.4g} N, |F_x| / F_z at most {float(b.friction.max()):.3g} "
            f"and {cop}")


def contact_words_ds(b: fu.WindowBounds) -> str:
    """Both feet's reaction over a double-support funnel, in words (:meth:`hybridwalk.tube.closed_loop.ModeLoop.support_reaction`)."""
    fz = float(b.normal_force.min())
    if fz <= 0:
        return f"the feet's total normal force is not proved positive over the funnel (its lower bound is {fz:.4g} N)"
    heel, toe = (float(v) for v in b.cop_margin.min(axis=0))
    zmp = ("the chain plant's zero-moment point at least "
           + " and ".join(f"{1e3 * v:.3g} mm {'inside' if v > 0 else 'beyond'} the {name}" for name, v in
                          ((("rear heel", heel), ("front toe", toe)))) if np.isfinite(min(heel, toe))
           else "the zero-moment point not bounded")
    return (f"the feet's total normal force at least {fz:.4g} N, their total |F_x| / F_z at most "
            f"{float(b.friction.max()):.3g} (how they share it is not modelled) and {zmp}")


def dwell_words(rec: dict[str, Any], t1: float) -> str:
    """The claim's sentence on the mode of a double-support stretch: assumed; the FSM's dwell after
    the chain walk's switch into it keeps the walk itself there."""
    until = min(rec["entered_walk"] + rec["dwell"], t1)
    return (f"; that the solutions stay in DS is assumed, not proved (the guards out of DS are not evaluated over "
            f"the funnel; the FSM's dwell keeps the chain walk itself in DS from its switch at "
            f"{rec['entered_walk']:.3f} s until {until:.3f} s at least)")
