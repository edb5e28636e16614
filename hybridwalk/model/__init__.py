"""Stage 1, the model: robots as data.

* :mod:`hybridwalk.model.chain`: :class:`Model`, :class:`Mode`, :class:`Link`, :class:`Drive`
  (frozen), loading and validating model TOML files (:func:`load_model`);
* :mod:`hybridwalk.model.gains`: controller gains K1, K2, K3 per mode (:func:`load_gains`);
* :mod:`hybridwalk.model.modes`: the walk's mode graph (DS, LSS, RSS), the FSM's transition
  table, the reset maps between mode coordinates;
* :mod:`hybridwalk.model.postures`: the nominal postures each analysis is read at;
* :mod:`hybridwalk.model.urdf`: URDF export of one mode's chain;
* :mod:`hybridwalk.model.biped`: the physical robot, a floating-base sagittal tree assembled from
  the chains (:func:`~hybridwalk.model.biped.planar_biped`), with its feet and drives;
* :mod:`hybridwalk.model.names` (the one name pattern), :mod:`hybridwalk.model.limits` (the
  documented caps and physical ranges), :mod:`hybridwalk.model.loading` (reading model and gain
  files within those limits).

Nothing here imports sympy, CasADi or a solver.
"""

from hybridwalk.model.chain import (Drive, Link, Mode, Model, builtin_models, load_model, model_from_dict,
                                    planar_chain)

__all__ = ["Drive", "Link", "Mode", "Model", "builtin_models", "load_model", "model_from_dict", "planar_chain"]
