"""The gain sets a funnel is compared on (issue 14, item 7): one list, read by ``hybridwalk tube
--compare-gains`` (:mod:`hybridwalk.tube_gains`), its re-check in the report and the funnel study.

In this order, each a :class:`GainSet` (``key``, ``label``, the :class:`hybridwalk.model.gains.Gains`,
``source``):

* ``shipped``: the gains shipped for the model (``hybridwalk/data/gains/<model>.toml``);
* ``table_ii``: the shipped gains with K1 the uniform value (the same for every drive) that gives
  the paper's Table II lambda_min(T) of the mode's column (DS, or SS for a single support):
  :func:`hybridwalk.per_mode.theorems.uniform_K1_for_lambda` of that mode and
  :data:`hybridwalk.per_mode.modes.TABLE_II` (the certificate's ``paper.recovered``; the paper
  implies no K2 and K3, so they stay the shipped ones);
* ``retuned``, ``robust``, ``tube``, ``tube_rates``: the gain files ``gains-switched.toml``
  (``hybridwalk tune --switched``), ``gains-robust.toml`` (``hybridwalk robust --tune``),
  ``gains-tube.toml`` (the tube synthesis) and ``gains-tube-rates.toml`` (the tube synthesis for
  the law with the rates feedforward, ``tube --synthesise --feedforward rates``, compared with it)
  in the model's output folder, each when the file is there;
* ``shipped+rates``, ``tube+rates``: the shipped and the synthesised gains again, the law with
  the reference-rate feedforward K2 theta_d' + K3 q_d' (:func:`hybridwalk.derivation.laws.rate_feedforward`,
  beyond the paper; ``feedforward`` of the set), the second when its file is there.

A set's ``feedforward`` None is the comparison's own (``FunnelOptions.feedforward``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains, load_gains
from hybridwalk.per_mode.modes import TABLE_II
from hybridwalk.per_mode.theorems import uniform_K1_for_lambda

__all__ = ["GainSet", "GAIN_FILES", "FILE_FEEDFORWARDS", "FEEDFORWARD_SETS", "gain_sets", "table_ii_gains", "table_ii_column"]

#: (key, label, file name in the model's output folder) of the gain sets read from files.
GAIN_FILES = (("retuned", "retuned for the switched certificate", "gains-switched.toml"),
              ("robust", "robust over the parameter box", "gains-robust.toml"),
              ("tube", "synthesised for the funnel", "gains-tube.toml"),
              ("tube_rates", "synthesised for the funnel of the law with the rate feedforward (beyond the paper)",
               "gains-tube-rates.toml"))
#: The gain files that are for a law with a feedforward (key -> GainSet.feedforward).
FILE_FEEDFORWARDS = {"tube_rates": "rates"}


#: The sets compared again with the reference-rate feedforward ("rates"), when they are there.
FEEDFORWARD_SETS = ("shipped", "tube")


@dataclass(frozen=True)
class GainSet:
    """One compared gain set: its ``key`` (a record's name for it), ``label`` (the report's),
    ``gains``, ``source`` (where they come from, in words) and the law's ``feedforward`` (None:
    the comparison's)."""

    key: str
    label: str
    gains: Gains
    source: str
    feedforward: str | None = None


def table_ii_column(model: Model, mode_name: str) -> str:
    """The column of the paper's Table II for a mode: "ds" (more link angles than drives: both
    feet on the ground) or "ss"."""
    S = np.asarray(model.mode(mode_name).S)
    return "ds" if S.shape[0] != S.shape[1] else "ss"


def table_ii_gains(model: Model, shipped: Gains) -> Gains:
    """``shipped`` with each mode's K1 the uniform value giving Table II's lambda_min(T) of its
    column (:func:`table_ii_column`), a mirror mode's that of its source."""
    modes = dict(shipped.modes)
    for mode in model.modes:
        if mode.mirror_of is None:
            K1 = uniform_K1_for_lambda(mode, TABLE_II[table_ii_column(model, mode.name)]["lambda_min_T"])
            modes[mode.name] = replace(modes[mode.name], K1=np.full(mode.n_drives, K1))
    for mode in model.modes:
        if mode.mirror_of is not None:
            modes[mode.name] = modes[mode.mirror_of]
    return replace(shipped, modes=modes, source="Table II lambda_min(T)")


def gain_sets(model: Model, folder: str | Path | None = None) -> list[GainSet]:
    """The gain sets of the module docstring; the files are read from ``folder`` (the model's
    output folder, OUT/<model>) when they are there (none when ``folder`` is None)."""
    shipped = load_gains(None, model)
    sets = [GainSet("shipped", "shipped", shipped, f"hybridwalk/data/gains/{model.name}.toml"),
            GainSet("table_ii", "paper's Table II (uniform K1; K2, K3 shipped)", table_ii_gains(model, shipped),
                    "the shipped gains, K1 from Table II's lambda_min(T) (uniform_K1_for_lambda)")]
    for key, label, name in GAIN_FILES:
        path = None if folder is None else Path(folder) / name
        if path is not None and path.is_file():
            sets.append(GainSet(key, label, load_gains(path, model), name, FILE_FEEDFORWARDS.get(key)))
    by_key = {s.key: s for s in sets}
    for key in FEEDFORWARD_SETS:
        if key in by_key:
            s = by_key[key]
            sets.append(GainSet(f"{key}+rates", f"{s.label}, with the rate feedforward (beyond the paper)", s.gains,
                                s.source, "rates"))
    return sets
