"""The walks the pipeline runs (stage 9, beside :mod:`hybridwalk.pipeline`); no sympy, so ``simulate`` starts quickly.

* :func:`simulate_walk`: the switched closed loop on the paper's mode chains, written to
  ``OUT/walk/<model>/`` (:func:`walk_directory`);
* :data:`PHYSICAL_PLANTS`: the plants by name (``hybridwalk simulate --plant``), each a factory of
  the model: MuJoCo (:mod:`hybridwalk.walk.mujoco_plant`) and hybridwalk's rigid-contact plant
  (:mod:`hybridwalk.walk.rigid_plant`, on the sympy-derived :mod:`hybridwalk.derivation.floating`);
* :func:`simulate_physical_walk`: a walk on one of them, written to
  ``OUT/walk-<plant>-<ds reference>[-ff-<feedforward>]/<model>/`` (:mod:`hybridwalk.walk.physical_outputs`);
* :func:`physical_visited`: the configurations the physical walk visits, for the per-mode walk
  boxes of the certificate (:func:`hybridwalk.pipeline.certify`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hybridwalk.errors import OptionError
from hybridwalk.files import check_replaceable, output_path
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains

if TYPE_CHECKING:
    from hybridwalk.walk.sim import SimResult
    from hybridwalk.walk.trajectory import Walk

__all__ = ["WALK_FOLDER", "walk_directory", "WalkRun", "simulate_walk", "PHYSICAL_PLANTS", "simulate_physical_walk",
           "physical_visited"]

#: Where a walk's files live below an output folder: ``OUT/walk/<model>`` (``simulate`` writes
#: there, ``report`` reads from there).
WALK_FOLDER = "walk"


def walk_directory(out: str | Path, model: Model) -> Path:
    """The folder of a model's simulated walk below ``out``: ``out/walk/<model>`` (checked by
    :func:`hybridwalk.files.output_path`)."""
    return output_path(out, WALK_FOLDER, model.name)


@dataclass(frozen=True)
class WalkRun:
    """What :func:`simulate_walk` did: the folder written, the run, its plan and its summary
    (:func:`hybridwalk.walk.sim.summarize`, wall-clock figures included)."""

    directory: Path
    result: SimResult
    walk: Walk
    summary: dict[str, Any]

    @property
    def completed(self) -> bool:
        """The run reached the end of the plan (no fall, no numerical failure)."""
        return self.result.status == "completed"


def _check_duration(duration: float) -> None:
    """A walk's ``duration`` is in (0, :data:`hybridwalk.walk.MAX_DURATION_S`] s (its time series is kept in memory)."""
    from hybridwalk.walk import MAX_DURATION_S, SIMULATION_BYTES_PER_SECOND

    if not (isinstance(duration, (int, float)) and 0 < duration <= MAX_DURATION_S):
        raise OptionError(f"duration must be in (0, {MAX_DURATION_S:g}] s (MAX_DURATION_S: the time series is kept in "
                          f"memory, about {SIMULATION_BYTES_PER_SECOND / 1e6:g} MB per simulated second), "
                          f"got {duration!r}")


def simulate_walk(model: Model, gains: Gains, duration: float, *, out: str | Path = "certificates",
                  derivations: str | Path = "derivations", compile: bool = True, ds_reference: str = "average",
                  timeseries: bool = True, drives=None, gc_ramp: float = 0.0, walk_fields: dict | None = None,
                  feedforward: str = "none") -> WalkRun:
    """Plan a walk of ``duration`` seconds on the generated functions in ``derivations/<model>``,
    simulate the switched closed loop with ``gains`` and write its files to ``out/walk/<model>``
    (:func:`walk_directory`, where :func:`hybridwalk.pipeline.write_report` finds them), all at once. ``duration`` is
    at most :data:`hybridwalk.walk.MAX_DURATION_S` (the run's time series is kept in memory); the
    output folder is checked before the walk is planned. ``drives`` (a
    :class:`hybridwalk.model.drives.DriveLimits`), ``gc_ramp`` and ``feedforward`` (the reference-rate
    feedforward, "none": the paper's law): :class:`hybridwalk.walk.sim.SimOptions`; ``walk_fields``:
    :class:`hybridwalk.walk.trajectory.WalkOptions` fields over the defaults. The folder is the same
    for every ``ds_reference`` and ``feedforward`` (the summary records both)."""
    from hybridwalk.files import write_directory
    from hybridwalk.walk.artifacts import open_artifacts
    from hybridwalk.walk.outputs import WALK_FILES, simulation_files
    from hybridwalk.walk.plant import PlantOptions
    from hybridwalk.walk.sim import SimOptions, simulate, summarize
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    _check_duration(duration)
    options = SimOptions(plant=PlantOptions(compile=compile), ds_reference=ds_reference, drives=drives,
                         gc_ramp=gc_ramp, feedforward=feedforward)
    directory = walk_directory(out, model)
    check_replaceable(directory, WALK_FILES)
    artifacts = open_artifacts(model, Path(derivations) / model.name)
    walk = plan_walk(artifacts, WalkOptions.for_duration(duration, **(walk_fields or {})))
    result = simulate(artifacts, gains, walk, options)
    summary = summarize(result, walk, model)
    write_directory(directory, simulation_files(result, walk, model, timeseries=timeseries, summary=summary),
                    WALK_FILES)
    return WalkRun(directory, result, walk, summary)


def _mujoco_plant(model: Model):
    from hybridwalk.model.biped import planar_biped
    from hybridwalk.walk.mujoco_plant import MujocoPlant

    return MujocoPlant(planar_biped(model))


def _rigid_plant(model: Model):
    from hybridwalk.derivation.floating import floating_functions
    from hybridwalk.model.biped import planar_biped
    from hybridwalk.walk.rigid_plant import RigidContactPlant, RigidPlantOptions

    return RigidContactPlant(floating_functions(planar_biped(model)), RigidPlantOptions(compiled=True))


#: The physical plants by name (``hybridwalk simulate --plant``), each a factory of the model.
PHYSICAL_PLANTS = {"mujoco": _mujoco_plant, "rigid": _rigid_plant}


def simulate_physical_walk(model: Model, gains: Gains, duration: float, *, plant: str = "mujoco",
                           out: str | Path = "certificates", derivations: str | Path = "derivations",
                           ds_reference: str = "average", drives=None, gc_ramp: float = 0.0,
                           timeseries: bool = True, walk_fields: dict | None = None,
                           feedforward: str = "none") -> tuple[Path, dict[str, Any]]:
    """Plan the walk of ``duration`` s (as :func:`simulate_walk`), run it on
    the physical plant ``plant`` (:data:`PHYSICAL_PLANTS`) with the drive limits ``drives`` (None:
    the 100 V clamp alone) and write its files (:mod:`hybridwalk.walk.physical_outputs`) to
    ``out/walk-<plant>-<ds_reference>/<model>`` (``-ff-<feedforward>`` appended to the first part
    with a ``feedforward`` other than "none",
    :func:`hybridwalk.walk.physical_outputs.physical_walk_folder`), all at once; returns (folder,
    summary, wall-clock figures included); ``duration``, ``walk_fields`` and ``feedforward`` as for
    :func:`simulate_walk`."""
    from hybridwalk.files import write_directory
    from hybridwalk.walk.artifacts import open_artifacts
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, summarize_physical
    from hybridwalk.walk.physical_outputs import PHYSICAL_WALK_FILES, physical_walk_files, physical_walk_folder
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    if plant not in PHYSICAL_PLANTS:
        raise OptionError(f"unknown physical plant {plant!r} (known: {', '.join(PHYSICAL_PLANTS)})")
    _check_duration(duration)
    options = PhysicalOptions(ds_reference=ds_reference, drives=drives, gc_ramp=gc_ramp, feedforward=feedforward)
    directory = output_path(out, physical_walk_folder(plant, ds_reference, feedforward), model.name)
    check_replaceable(directory, PHYSICAL_WALK_FILES)
    simulator = PHYSICAL_PLANTS[plant](model)
    artifacts = open_artifacts(model, Path(derivations) / model.name)
    walk = plan_walk(artifacts, WalkOptions.for_duration(duration, **(walk_fields or {})))
    result = simulate_physical(artifacts, gains, walk, simulator, options)
    summary = summarize_physical(result, walk, simulator.biped, model) | {"plant": plant}
    write_directory(directory, physical_walk_files(result, summary, model, simulator.biped, timeseries=timeseries),
                    PHYSICAL_WALK_FILES)
    return directory, summary


def physical_visited(model: Model, gains: Gains, artifacts, walk, say) -> tuple[str, dict] | None:
    """(source, mode -> range) of the default walk on MuJoCo (per-leg DS reference, the model's
    shipped drive limits if any): the configurations the physical walk visits, for the per-mode
    walk boxes; None when it does not complete (the chain walk's are used then)."""
    from hybridwalk.model.drives import drive_limits_path, shipped_drive_limits
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, visited_ranges

    drives = shipped_drive_limits(model) if drive_limits_path(model) is not None else None
    result = simulate_physical(artifacts, gains, walk, PHYSICAL_PLANTS["mujoco"](model),
                               PhysicalOptions(ds_reference="per_leg", drives=drives))
    if result.status != "completed":
        if say:
            say(f"the physical walk (MuJoCo) did not complete ({result.message}): walk boxes from the chain walk")
        return None
    return (f"the default walk of {walk.options.duration:g} s on MuJoCo (hybridwalk.walk.closed_loop, DS reference "
            f"per_leg, drive limits {drives.source if drives else 'none'})", visited_ranges(result, model))
