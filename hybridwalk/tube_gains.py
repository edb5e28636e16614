"""Stage 9: the funnel along the same stretch of the walk for each gain set (issue 14, item 7),
``hybridwalk tube --compare-gains``: OUT/<model>/tube-gains.json.

For each :class:`hybridwalk.tube.gain_sets.GainSet` of :func:`hybridwalk.tube.gain_sets.gain_sets`
(shipped, the paper's Table II K1, and the retuned, robust and tube-synthesised gain files in the
model's output folder when they are there), :func:`hybridwalk.tubes.funnel_along_walk` with those
gains and one set of :class:`hybridwalk.tubes.FunnelOptions`: the chain walk simulated with them,
the stretch, the metric, every window's bounds and the funnel check, as in ``hybridwalk tube``.
Each entry of the record's ``compared`` list holds the set's ``key``, ``label`` and ``source``,
the gains of the stretch's mode it was computed for (``gains``: K1, K2, K3) and the full funnel
record (``funnel``: its own verdict, claim and check data), so each is re-checked on its own
(:func:`recheck_compared`), exactly as tube.json's record.

A separate file, not a part of tube.json: tube.json's record (the funnel of the certificate's
gains) stays what ``hybridwalk tube`` writes, and the comparison is a stage of its own in ``make
report`` (its inputs include the gain files other stages write; tube.json's do not).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hybridwalk.errors import ArtifactError
from hybridwalk.files import output_path, write_file
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains, ModeGains
from hybridwalk.records import as_lists
from hybridwalk.tube.processes import in_processes
from hybridwalk.tube.gain_sets import GainSet, gain_sets
from hybridwalk.tubes import TUBE_FILE, FunnelOptions, funnel_along_walk, recheck_funnel, tube_bytes

__all__ = ["TUBE_GAINS_FILE", "compare_gains", "set_options", "write_compared", "recheck_compared", "mode_gains", "compared_for_report"]

TUBE_GAINS_FILE = "tube-gains.json"
KIND = "funnel_gains"


def compare_gains(model: Model, artifacts, sets: list[GainSet], options: FunnelOptions = FunnelOptions(), *,
                  workers: int = 1) -> dict[str, Any]:
    """The record of the module docstring: one funnel per gain set of ``sets`` over the stretch
    of ``options``, the sets in ``workers`` processes, each funnel in one (the result does not
    depend on ``workers``: each funnel depends on its gains alone)."""
    jobs = [(s.gains, set_options(options, s)) for s in sets]
    records = in_processes(_funnel_record, (model, artifacts), jobs, workers)
    compared = [{"key": s.key, "label": s.label, "source": s.source, "gains": _mode_gains_record(s.gains, options.mode),
                 "funnel": r} for s, r in zip(sets, records)]
    return {"kind": KIND, "model": model.name, "options": dict(options.__dict__), "compared": compared}


def set_options(options: FunnelOptions, gain_set: GainSet) -> FunnelOptions:
    """The comparison's ``options`` for one gain set: its own feedforward when it has one."""
    return options if gain_set.feedforward is None else replace(options, feedforward=gain_set.feedforward)


def write_compared(model: Model, record: dict[str, Any], out: str | Path) -> Path:
    """Write ``out/<model>/tube-gains.json`` (atomically, as :func:`hybridwalk.tubes.tube_bytes`)."""
    return write_file(output_path(out, model.name, TUBE_GAINS_FILE), tube_bytes(record))


def mode_gains(g: dict[str, Any]) -> ModeGains:
    """The gains of one mode from a record's {"K1", "K2", "K3"} (a ``compared`` entry's ``gains``,
    a certificate mode's); ValueError, KeyError or TypeError when malformed."""
    return ModeGains(*(np.asarray(g[k], float) for k in ("K1", "K2", "K3")))


def recheck_compared(record: dict[str, Any], model: Model, artifacts, sets: list[GainSet], *, workers: int = 1,
                     rechecked: tuple[dict[str, Any], ModeGains] | None = None) -> list[str]:
    """For each entry of a tube-gains.json record, "" when it follows, else why not: its gain set
    is one of ``sets`` (today's, :func:`hybridwalk.tube.gain_sets.gain_sets`) with the same gains
    for the stretch's mode, its funnel's options are the record's, and its funnel record
    re-checks with its gains (:func:`hybridwalk.tubes.recheck_funnel`), the entries in
    ``workers`` processes. ``rechecked``: a funnel record and gains already re-checked by the
    caller (tube.json's); an entry equal to it in both is not computed twice. ValueError when
    the record is not a tube-gains.json record of this model."""
    if (not isinstance(record, dict) or record.get("kind") != KIND or record.get("model") != model.name
            or not isinstance(record.get("compared"), list) or not isinstance(record.get("options"), dict)):
        raise ValueError(f"not a {TUBE_GAINS_FILE} record of {model.name}")
    try:
        options = FunnelOptions(**record["options"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"its options are not a funnel's ({str(exc)[:80]})") from None
    today = {s.key: s for s in sets}
    wanted = {s.key: dict(set_options(options, s).__dict__) for s in sets}
    why: list[str] = []
    todo: list[tuple[int, dict, ModeGains]] = []
    for i, entry in enumerate(record["compared"]):
        try:
            gains, funnel, key = mode_gains(entry["gains"]), entry["funnel"], entry["key"]
            same_options = funnel["options"] == wanted.get(key) and funnel["mode"] == options.mode
        except (KeyError, TypeError, ValueError) as exc:
            why.append(f"the entry is malformed ({type(exc).__name__}: {str(exc)[:80]})")
            continue
        now = today.get(key) if isinstance(key, str) else None
        if now is None:
            why.append(f"its gain set {key!r} is not there now")
        elif not _same_gains(gains, now.gains.mode(options.mode)):
            why.append(f"its gains are not {now.source}'s now")
        elif not same_options:
            why.append("its funnel's options are not the comparison's")
        elif rechecked is not None and funnel == rechecked[0] and _same_gains(gains, rechecked[1]):
            why.append("")
        else:
            why.append("")
            todo.append((i, funnel, gains))
    results = in_processes(_recheck, (model, artifacts), [(f, g) for _, f, g in todo], workers)
    for (i, _, _), result in zip(todo, results):
        why[i] = result
    return why


def compared_for_report(folder: Path, model: Model, certificate_gains: dict[str, dict], *,
                        workers: int = 1) -> dict[str, Any] | None:
    """tube-gains.json in ``folder`` (the model's output folder) re-checked for the report
    (:func:`recheck_compared` against today's gain sets there), as
    :func:`hybridwalk.report.tube_gains.compared_blocks` takes it: {"record", "recheck",
    "not_compared"}; None when there is none. tube.json's record with the certificate's gains
    (``certificate_gains``: mode -> its K1, K2, K3), which the report re-checks itself, is not
    re-checked twice. ArtifactError when the file is not a tube-gains.json record of the model."""
    from hybridwalk.report.recheck import load_json_record
    from hybridwalk.walk.artifacts import open_artifacts

    path = Path(folder) / TUBE_GAINS_FILE
    if not path.is_file():
        return None
    record = load_json_record(path)
    main, rechecked = Path(folder) / TUBE_FILE, None
    if main.is_file():
        tube = load_json_record(main)
        if tube.get("mode") in certificate_gains:
            rechecked = (tube, mode_gains(certificate_gains[tube["mode"]]))
    sets = gain_sets(model, folder)
    try:
        why = recheck_compared(record, model, open_artifacts(model), sets, workers=workers, rechecked=rechecked)
    except ValueError as exc:
        raise ArtifactError(f"{path}: {exc}; run `hybridwalk tube --compare-gains` again") from None
    keys = {e.get("key") for e in record["compared"] if isinstance(e, dict)}
    return {"record": record, "recheck": why, "not_compared": [s.label for s in sets if s.key not in keys]}


def _same_gains(a: ModeGains, b: ModeGains) -> bool:
    return all(np.array_equal(np.asarray(getattr(a, k), float), np.asarray(getattr(b, k), float))
               for k in ("K1", "K2", "K3"))


def _mode_gains_record(gains: Gains, mode: str) -> dict[str, list]:
    g = gains.mode(mode)
    return {"K1": as_lists(g.K1), "K2": as_lists(g.K2), "K3": as_lists(g.K3)}


def _funnel_record(shared: tuple, job: tuple[Gains, FunnelOptions]) -> dict[str, Any]:
    model, artifacts = shared
    return funnel_along_walk(model, job[0], artifacts, job[1]).record


def _recheck(shared: tuple, job: tuple[dict, ModeGains]) -> str:
    model, artifacts = shared
    return recheck_funnel(job[0], model, job[1], artifacts)
