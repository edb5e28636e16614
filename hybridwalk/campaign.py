"""Sampled campaigns over a parameter box, on Dask (issue 15 item 4; stage 9).

A campaign draws ``samples`` points of a model's parameter box (the intervals of the model file
or of a parameter-box file, :mod:`hybridwalk.model.parameter_box`) and, optionally, gain sets
around the given gains, and runs for each sample what a user would run for one robot:

1. **the per-mode certificates** of the sampled chains (paper Theorems 1 and 2 on the joint box
   ``limits``): the derivation (sympy, in memory), alpha (:func:`hybridwalk.per_mode.modes.alpha_run`),
   conditions (a), (b) and, where it decides the theorem ((b) holds and (a) does not), (a'), and
   the theorem's verdict (:func:`hybridwalk.per_mode.modes.theorem_of`), as ``hybridwalk certify``;
2. **a short simulated walk** (``walk_seconds``; 0 for none) with the sampled robot's generated
   functions, on MuJoCo (``plant="mujoco"``, the default: the whole biped with contacts,
   :mod:`hybridwalk.walk.mujoco_plant`, DS reference per leg) or on hybridwalk's chain plant
   (``"chain"``, :mod:`hybridwalk.walk.sim`): whether it completes with at least one single
   support taken ("numerical" pass, else "refuted"), the worst tracking error (rad), and the contact
   margins while a foot is loaded: the centre of pressure's smallest distance inside the sole (m;
   negative: outside), the smallest normal force over the weight, and the smallest friction
   margin mu F_z - |F_x| (N; MuJoCo only). On the chain plant the forces come from its formula
   (:mod:`hybridwalk.walk.plant`): the ZMP of the cart-table model stands for the centre of
   pressure, read where the normal force exceeds :data:`LOADED_FRACTION` of the weight.

**Sampling.** Sample k is drawn from ``numpy.random.default_rng([seed, k])``, so a sample does not
depend on how many others there are or on which worker runs it. Each interval of the box gets a
position s in [0, 1] (uniform) and the value lo + s (hi - lo); one position serves every source
mode's value of the same field of the same *named* drive or link (a drive is the same motor in
DS and in single support; the trunk is the same body), so the sampled robot is one robot where
the model names its parts alike. Parts named differently in different modes (DS's averaged legs,
single support's support and swing legs) are drawn independently: the box is the product of the
modes' boxes, as the interval certificate of :mod:`hybridwalk.per_mode.robust` reads it. A mirror
mode takes its source's sampled chain. Gains (``gain_spread`` > 0): each mode's K1, K2, K3 are
scaled by one factor each, uniform in [1 - spread, 1 + spread] (a mirror follows its source).

**Execution.** ``scheduler=None, workers=0`` runs in this process; ``workers=n`` starts a
``distributed.LocalCluster`` of n single-threaded worker processes; ``scheduler="tcp://host:port"``
uses an existing Dask cluster (its workers must have this version of hybridwalk). The table is
the same either way (:func:`campaign_table`, ordered by sample). Each sample is deterministic
(alpha's branch and bound without a wall-clock budget, the fixed-step simulation).

**Agreement with the interval certificate.** ``interval=True`` also certifies each mode over the
whole box (:func:`hybridwalk.per_mode.robust.certify_mode_over_box`, the nominal gains). A mode
certified over the box and a sample of the box that fails its theorem would contradict each
other; :class:`CampaignResult` records the check (``agreement``) and a contradiction is a
``check_failed`` verdict, never silently kept.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hybridwalk.files import output_path, write_directory
from hybridwalk.errors import OptionError
from hybridwalk.model.chain import Mode, Model
from hybridwalk.model.gains import Gains, ModeGains
from hybridwalk.model.parameter_box import with_values
from hybridwalk.verdicts import Verdict

__all__ = ["CampaignOptions", "Sample", "SampleResult", "CampaignResult", "sample_parameters", "evaluate_sample",
           "run_campaign", "campaign_table", "campaign_files", "write_campaign", "CAMPAIGN_FOLDER", "CAMPAIGN_FILES",
           "TABLE_COLUMNS", "check_scheduler_address"]

#: The fixed columns of the table (then one column per sampled value, ``<mode>.<part>.<name>.<field>``,
#: and per gain factor, ``<mode>.<K>``, then ``<mode>.theorem`` and ``<mode>.alpha_upper`` per mode).
TABLE_COLUMNS = ("sample", "certified", "walk", "walk_completed", "single_supports", "tracking_error_rad",
                 "support_margin_m", "min_normal_force_over_weight", "friction_margin_N")
#: The plants a campaign's walk may run on.
CAMPAIGN_PLANTS = ("mujoco", "chain")
#: Where a campaign's files go below an output folder: ``OUT/campaign/<model>/``.
CAMPAIGN_FOLDER = "campaign"
CAMPAIGN_FILES = ("samples.csv", "summary.json", "certified_fraction.png")
#: The ZMP margin is read where the normal force exceeds this fraction of the weight.
LOADED_FRACTION = 0.05
_ADDRESS = re.compile(r"(tcp|tls|inproc|ucx|ws|wss)://[A-Za-z0-9._\-\[\]:]{1,200}")


@dataclass(frozen=True)
class CampaignOptions:
    """What each sample runs; the budgets keep one sample to a few seconds on COMAN."""

    samples: int = 20
    seed: int = 0
    walk_seconds: float = 4.0     # 0: no walk
    plant: str = "mujoco"         # CAMPAIGN_PLANTS
    alpha_tol: float = 1e-2       # relative gap of alpha's branch and bound
    max_boxes: int = 50_000
    gain_spread: float = 0.0      # relative spread of the sampled gains (0: the given gains)
    interval: bool = False        # also certify each mode over the whole box (the agreement check)

    def __post_init__(self):
        if not (isinstance(self.samples, int) and 1 <= self.samples <= 100_000):
            raise OptionError(f"samples must be an integer in [1, 100000], got {self.samples!r}")
        if not (self.walk_seconds == 0 or 3.0 <= self.walk_seconds <= 60.0):
            raise OptionError(f"walk_seconds must be 0 (no walk) or in [3, 60] s, got {self.walk_seconds!r}")
        if self.plant not in CAMPAIGN_PLANTS:
            raise OptionError(f"plant must be one of {', '.join(CAMPAIGN_PLANTS)}, got {str(self.plant)[:40]!r}")
        if not 0.0 <= self.gain_spread < 1.0:
            raise OptionError(f"gain_spread must be in [0, 1), got {self.gain_spread!r}")

    def to_record(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, eq=False)
class Sample:
    """One point of the box: the sampled model and gains, and the sampled values by column."""

    index: int
    model: Model
    gains: Gains
    values: dict[str, float]


@dataclass(frozen=True)
class SampleResult:
    """What one sample gave (plain numbers; ``verdict`` per mode is the theorem's on ``limits``)."""

    index: int
    values: dict[str, float]
    theorems: dict[str, Verdict]
    alpha_upper: dict[str, float]
    walk: Verdict                 # "certified" is not used: a walk passes ("numerical") or fails ("refuted")
    walk_completed: bool | None
    single_supports: int | None
    tracking_error_rad: float | None
    support_margin_m: float | None
    min_normal_force_over_weight: float | None
    friction_margin_N: float | None
    seconds: float

    @property
    def certified(self) -> bool:
        return all(v == "certified" for v in self.theorems.values())

    def row(self) -> dict[str, Any]:
        out: dict[str, Any] = {"sample": self.index, "certified": self.certified, "walk": self.walk,
                               "walk_completed": self.walk_completed, "single_supports": self.single_supports,
                               "tracking_error_rad": self.tracking_error_rad, "support_margin_m": self.support_margin_m,
                               "min_normal_force_over_weight": self.min_normal_force_over_weight,
                               "friction_margin_N": self.friction_margin_N}
        out.update(self.values)
        for m in sorted(self.theorems):
            out[f"{m}.theorem"] = self.theorems[m]
            out[f"{m}.alpha_upper"] = self.alpha_upper[m]
        return out


# ------------------------------------------------------------------------------------ sampling


def _value_key(mode: Mode, part: str, index: int, field: str) -> tuple[str, str, str]:
    """The name one position serves (see the module docstring): drives and links by their name."""
    return part, getattr(mode, part)[index].name, field


def sample_parameters(model: Model, gains: Gains, options: CampaignOptions) -> list[Sample]:
    """The ``options.samples`` points of ``model``'s parameter box (module docstring)."""
    if not model.intervals and options.gain_spread == 0:
        raise OptionError(f"model {model.name!r} has no parameter intervals (give a parameter box) and the gain "
                          "spread is 0: there is nothing to sample")
    sources = {m.name: m for m in model.modes if m.mirror_of is None}
    keys = sorted({_value_key(sources[u.mode], u.part, u.index, u.field) for u in model.intervals})
    samples = []
    for k in range(options.samples):
        rng = np.random.default_rng([options.seed, k])
        pos = dict(zip(keys, rng.random(len(keys))))
        changes: dict[str, dict[tuple[str, int], dict[str, float]]] = {}
        values = {}
        for u in sorted(model.intervals, key=lambda u: (u.mode, u.part, u.index, u.field)):
            mode = sources[u.mode]
            v = u.lo + float(pos[_value_key(mode, u.part, u.index, u.field)]) * (u.hi - u.lo)
            v = min(max(v, u.lo), u.hi)
            changes.setdefault(u.mode, {}).setdefault((u.part, u.index), {})[u.field] = v
            values[f"{u.mode}.{u.part}.{getattr(mode, u.part)[u.index].name}.{u.field}"] = v
        sampled = {name: with_values(m, changes.get(name, {})) for name, m in sources.items()}
        modes = tuple(sampled[m.name] if m.mirror_of is None else
                      dataclasses.replace(m, links=sampled[m.mirror_of].links, drives=sampled[m.mirror_of].drives)
                      for m in model.modes)
        factors = rng.uniform(1 - options.gain_spread, 1 + options.gain_spread, (len(sources), 3)) \
            if options.gain_spread > 0 else None
        g = gains
        if factors is not None:
            per = {}
            for (name, _), f in zip(sorted(sources.items()), factors):
                mg = gains.mode(name)
                per[name] = ModeGains(mg.K1 * f[0], mg.K2 * f[1], mg.K3 * f[2])
                values.update({f"{name}.K1": float(f[0]), f"{name}.K2": float(f[1]), f"{name}.K3": float(f[2])})
            g = dataclasses.replace(gains, modes={m.name: per[m.mirror_of or m.name] for m in model.modes},
                                    source=f"{gains.source}; campaign sample {k}")
        samples.append(Sample(k, dataclasses.replace(model, modes=modes, intervals=(),
                                                     digest=f"{model.digest[:16]}-sample-{options.seed}-{k}"),
                              g, values))
    return samples


# ------------------------------------------------------------------------------------ one sample



def evaluate_sample(sample: Sample, options: CampaignOptions) -> SampleResult:
    """The per-mode certificates and the short walk of one sample (module docstring)."""
    from hybridwalk.derivation.codegen import mode_functions
    from hybridwalk.derivation.symbolic import derive_all
    from hybridwalk.per_mode.modes import CertifyOptions, alpha_run, condition_a, condition_a_prime, theorem_of
    from hybridwalk.per_mode.theorems import stiffness_matrix, theorem_margins

    t0 = time.perf_counter()
    model = sample.model
    derivations = derive_all(model)
    certify = CertifyOptions(tol=options.alpha_tol, max_boxes=options.max_boxes)
    theorems: dict[str, Verdict] = {}
    alpha_upper: dict[str, float] = {}
    done: dict[tuple, tuple[Verdict, float]] = {}
    for mode in model.modes:
        g = sample.gains.mode(mode.name)
        key = (mode.links, mode.drives, tuple(map(tuple, (g.K1, g.K2, g.K3))))
        if key not in done:
            d = derivations[mode.name]
            margins = theorem_margins(mode, g.K1, g.K2, g.K3)
            alpha = alpha_run(d, "limits", certify).bound
            a = condition_a(margins.lambda_min_T, alpha)
            decides = margins.condition_b == "certified" and a.verdict != "certified"   # else (a') changes nothing
            ap = condition_a_prime(d, stiffness_matrix(mode, g.K1), "limits", certify).verdict if decides else "not_run"
            done[key] = (theorem_of(a.verdict, ap, margins.condition_b).verdict, float(alpha.upper))
        theorems[mode.name], alpha_upper[mode.name] = done[key]
    walk = _walk(model, sample.gains, derivations, options, mode_functions) \
        if options.walk_seconds > 0 else ("not_run", None, None, None, None, None, None)
    return SampleResult(sample.index, sample.values, theorems, alpha_upper, *walk,
                        seconds=time.perf_counter() - t0)


def _walk(model: Model, gains: Gains, derivations, options: CampaignOptions, mode_functions) -> tuple:
    """(verdict, completed, single supports, tracking error, support margin, min normal force /
    weight, friction margin) of the sample's walk on ``options.plant``."""
    from hybridwalk.errors import HybridwalkError
    from hybridwalk.walk.artifacts import Artifacts
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    functions = {(name, short): f for name, d in derivations.items() for short, f in mode_functions(d).items()}
    artifacts = Artifacts.of_functions(model, functions)
    try:
        walk = plan_walk(artifacts, WalkOptions.for_duration(options.walk_seconds))
        out = (_mujoco_walk if options.plant == "mujoco" else _chain_walk)(model, gains, artifacts, walk)
    except HybridwalkError:
        return "refuted", False, 0, None, None, None, None
    completed, ss = out[0], out[1]
    return ("numerical" if completed and ss >= 1 else "refuted", *out)


def _chain_walk(model: Model, gains: Gains, artifacts, walk) -> tuple:
    """The chain plant (:mod:`hybridwalk.walk.sim`): the ZMP of its cart-table formula against the
    support soles where the normal force exceeds :data:`LOADED_FRACTION` of the weight."""
    from hybridwalk.model.modes import MODES
    from hybridwalk.walk.kinematics import WorldKinematics
    from hybridwalk.walk.sim import SimOptions, simulate, summarize

    result = simulate(artifacts, gains, walk, SimOptions())
    summary = summarize(result, walk, model)
    ss = sum(1 for m, _, b in result.segments() if m != "ds" and b < result.t[-1])
    foot = walk.options.foot
    weight = WorldKinematics(artifacts, foot).m_total * model.gravity   # the weight the FSM is scaled by
    ds, left = result.mode == MODES.index("ds"), result.mode == MODES.index("lss")
    xl, xr = result.ankle_left[:, 0], result.ankle_right[:, 0]
    lo = np.where(ds, np.minimum(xl, xr), np.where(left, xl, xr)) - foot.heel
    hi = np.where(ds, np.maximum(xl, xr), np.where(left, xl, xr)) + foot.toe
    loaded = result.F_z > LOADED_FRACTION * weight
    margin = float(np.min(np.minimum(result.zmp - lo, hi - result.zmp)[loaded])) if loaded.any() else None
    return (result.status == "completed", ss, float(summary["tracking_error_rad"]["active_mode_max"]), margin,
            float(np.min(result.F_z) / weight), None)


def _mujoco_walk(model: Model, gains: Gains, artifacts, walk) -> tuple:
    """MuJoCo (:mod:`hybridwalk.walk.mujoco_plant`, DS reference per leg): the contact margins
    of :func:`hybridwalk.walk.closed_loop.summarize_physical` while each foot is loaded, the
    smallest over the two feet."""
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, summarize_physical
    from hybridwalk.walks import PHYSICAL_PLANTS

    simulator = PHYSICAL_PLANTS["mujoco"](model)
    result = simulate_physical(artifacts, gains, walk, simulator, PhysicalOptions(ds_reference="per_leg"))
    summary = summarize_physical(result, walk, simulator.biped, model)
    ss = sum(1 for t, _, b in result.switches if b != "ds" and t < result.t[-1])
    margins = [f["viability_while_loaded"] for f in summary["feet"].values() if f["viability_while_loaded"]]
    weight = simulator.biped.mass * simulator.biped.gravity

    def low(key: str) -> float | None:
        return min(m[key] for m in margins) if margins else None
    cop = min(low("cop_to_heel_min_m"), low("cop_to_toe_min_m")) if margins else None
    return (result.status == "completed", ss, float(summary["tracking_error_rad"]["max"]), cop,
            None if not margins else low("F_z_min_N") / weight, low("friction_min_N"))


# ------------------------------------------------------------------------------------ the campaign


@dataclass(frozen=True, eq=False)
class CampaignResult:
    """The samples' results (ordered), the interval certificate per mode when asked for, and the
    agreement between the two (``agreement``: "certified" when no sample of a box-certified mode
    fails, "check_failed" when one does, "not_run" without the interval certificate)."""

    model: str
    options: CampaignOptions
    results: tuple[SampleResult, ...]
    interval: dict[str, Verdict] | None
    agreement: Verdict
    disagreements: tuple[str, ...]
    where: str
    seconds: float

    @property
    def certified_fraction(self) -> float:
        return sum(r.certified for r in self.results) / len(self.results)

    def to_record(self) -> dict[str, Any]:
        """summary.json (no timings: a re-run writes the same file)."""
        walks = [r for r in self.results if r.walk != "not_run"]
        return {"model": self.model, "options": self.options.to_record(), "samples": len(self.results),
                "certified": sum(r.certified for r in self.results),
                "certified_fraction": self.certified_fraction,
                "per_mode_certified": {m: sum(r.theorems[m] == "certified" for r in self.results)
                                       for m in sorted(self.results[0].theorems)},
                "walks_passed": sum(r.walk == "numerical" for r in walks) if walks else None,
                "interval_certificate": self.interval, "agreement": self.agreement,
                "disagreements": list(self.disagreements)}


def check_scheduler_address(address: str) -> str:
    """A Dask scheduler address (``tcp://host:port``, or another Dask protocol), refused otherwise."""
    if not isinstance(address, str) or not _ADDRESS.fullmatch(address):
        raise OptionError(f"--scheduler: not a Dask scheduler address such as tcp://127.0.0.1:8786, got "
                          f"{str(address)[:80]!r}")
    return address


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int):
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(check_scheduler_address(scheduler), timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise OptionError(f"--scheduler {scheduler}: cannot connect ({str(exc).splitlines()[0][:120]})") from None
        with client:
            yield client, f"Dask cluster at {scheduler}"
        return
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client, f"distributed.LocalCluster, {workers} single-threaded worker process(es)"


def run_campaign(model: Model, gains: Gains, options: CampaignOptions = CampaignOptions(), *,
                 scheduler: str | None = None, workers: int = 0,
                 progress: Callable[[int, int], None] | None = None) -> CampaignResult:
    """Draw the samples, evaluate them (in process, on a LocalCluster or at ``scheduler``) and
    check them against the interval certificate when ``options.interval`` (module docstring)."""
    if not (isinstance(workers, int) and 0 <= workers <= 256):
        raise OptionError(f"workers must be an integer in [0, 256], got {workers!r}")
    t0 = time.perf_counter()
    samples = sample_parameters(model, gains, options)
    if scheduler is None and workers == 0:
        results = []
        for s in samples:
            results.append(evaluate_sample(s, options))
            if progress:
                progress(len(results), len(samples))
        where = "in process"
    else:
        from distributed import as_completed

        with _client(scheduler, workers) as (client, where):
            futures = client.map(evaluate_sample, samples, options=options, pure=False)
            for n, _ in enumerate(as_completed(futures), 1):
                if progress:
                    progress(n, len(samples))
            results = client.gather(futures)
    results = tuple(sorted(results, key=lambda r: r.index))
    interval, agreement, bad = None, "not_run", ()
    if options.interval:
        interval = _interval_verdicts(model, gains, options)
        bad = tuple(f"sample {r.index}: {m} fails its theorem, but {m} is certified over the box"
                    for r in results for m, v in r.theorems.items()
                    if interval.get(m) == "certified" and v != "certified" and options.gain_spread == 0)
        agreement = "check_failed" if bad else "certified"
    return CampaignResult(model.name, options, results, interval, agreement, bad, where, time.perf_counter() - t0)


def _interval_verdicts(model: Model, gains: Gains, options: CampaignOptions) -> dict[str, Verdict]:
    """The theorem's verdict on ``limits`` over the whole box, per mode (the nominal gains;
    :func:`hybridwalk.synthesis.robust.certify_over_box`)."""
    from hybridwalk.per_mode.modes import CertifyOptions
    from hybridwalk.synthesis.robust import certify_over_box

    over = certify_over_box(model, gains, CertifyOptions(tol=options.alpha_tol, max_boxes=options.max_boxes))
    return {name: r.boxes["limits"].theorem.verdict for name, r in over.items()}


def campaign_table(result: CampaignResult) -> str:
    """The table as CSV text: one row per sample, columns :data:`TABLE_COLUMNS`, then the sampled
    values and the per-mode verdicts (sorted names); floats with repr (exact round trip)."""
    rows = [r.row() for r in result.results]
    extra = sorted({k for row in rows for k in row} - set(TABLE_COLUMNS))
    columns = [*TABLE_COLUMNS, *extra]

    def cell(v) -> str:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        if isinstance(v, bool):
            return "true" if v else "false"
        return repr(float(v)) if isinstance(v, float) else str(v)
    lines = [",".join(columns)] + [",".join(cell(row.get(c)) for c in columns) for row in rows]
    return "\n".join(lines) + "\n"


def campaign_files(result: CampaignResult) -> dict[str, bytes]:
    """The folder's files (:data:`CAMPAIGN_FILES`): the table, the summary and the figure."""
    from hybridwalk.report.campaign import certified_fraction_figure

    rows = [r.row() for r in result.results]
    sampled = sorted(result.results[0].values)
    summary = json.dumps(result.to_record(), indent=1, sort_keys=True) + "\n"
    return {"samples.csv": campaign_table(result).encode(), "summary.json": summary.encode(),
            "certified_fraction.png": certified_fraction_figure(rows, sampled, result.model)}


def write_campaign(out: str | Path, result: CampaignResult) -> Path:
    """Write the campaign's folder ``OUT/campaign/<model>/`` at once (replacing only a campaign folder)."""
    folder = output_path(out, CAMPAIGN_FOLDER, result.model)
    write_directory(folder, campaign_files(result), CAMPAIGN_FILES)
    return folder
