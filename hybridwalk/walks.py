"""The walks on physical plants that the pipeline runs (stage 9, beside :mod:`hybridwalk.pipeline`).

* :data:`PHYSICAL_PLANTS`: the plants by name (``hybridwalk simulate --plant``), each a factory of
  the model: MuJoCo (:mod:`hybridwalk.walk.mujoco_plant`) and hybridwalk's rigid-contact plant
  (:mod:`hybridwalk.walk.rigid_plant`, on the sympy-derived :mod:`hybridwalk.derivation.floating`);
* :func:`simulate_physical_walk`: a walk on one of them, written to
  ``OUT/walk-<plant>-<ds reference>/<model>/`` (:mod:`hybridwalk.walk.physical_outputs`);
* :func:`physical_visited`: the configurations the physical walk visits, for the per-mode walk
  boxes of the certificate (:func:`hybridwalk.pipeline.certify`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hybridwalk.errors import OptionError
from hybridwalk.files import check_replaceable, output_path
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains

__all__ = ["PHYSICAL_PLANTS", "simulate_physical_walk", "physical_visited"]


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
                           timeseries: bool = True, walk_fields: dict | None = None) -> tuple[Path, dict[str, Any]]:
    """Plan the walk of ``duration`` s (as :func:`hybridwalk.pipeline.simulate_walk`), run it on
    the physical plant ``plant`` (:data:`PHYSICAL_PLANTS`) with the drive limits ``drives`` (None:
    the 100 V clamp alone) and write its files (:mod:`hybridwalk.walk.physical_outputs`) to
    ``out/walk-<plant>-<ds_reference>/<model>``, all at once; returns (folder, summary, wall-clock
    figures included); ``walk_fields``: :class:`hybridwalk.walk.trajectory.WalkOptions` fields over the defaults."""
    from hybridwalk.files import write_directory
    from hybridwalk.walk.artifacts import open_artifacts
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, summarize_physical
    from hybridwalk.walk.physical_outputs import PHYSICAL_WALK_FILES, physical_walk_files, physical_walk_folder
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    if plant not in PHYSICAL_PLANTS:
        raise OptionError(f"unknown physical plant {plant!r} (known: {', '.join(PHYSICAL_PLANTS)})")
    options = PhysicalOptions(ds_reference=ds_reference, drives=drives, gc_ramp=gc_ramp)
    directory = output_path(out, physical_walk_folder(plant, ds_reference), model.name)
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
