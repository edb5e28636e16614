"""The walk: the generated functions at run time (CasADi only, never sympy) and what runs on them.

* :mod:`hybridwalk.walk.artifacts`: ``derivations/<model>/`` opened and checked against the model;
* :mod:`hybridwalk.walk.kinematics`, :mod:`hybridwalk.walk.trajectory`: world kinematics, the
  reference gait (ZMP preview, inverse kinematics);
* :mod:`hybridwalk.walk.fsm`: the foot-force finite state machine;
* :mod:`hybridwalk.walk.controller`: the controller runtime (Python and C);
  :mod:`hybridwalk.walk.saturation`: the drives' voltage and current limits as one saturation;
* :mod:`hybridwalk.walk.plant`, :mod:`hybridwalk.walk.sim`: the simulated robot and the switched
  closed loop; :mod:`hybridwalk.walk.gait`: the walk's phase timing, what the switched
  certificates are read against; :mod:`hybridwalk.walk.outputs`: files and figures of a walk;
* :mod:`hybridwalk.walk.physical`, :mod:`hybridwalk.walk.closed_loop`: the whole robot on a
  physical plant (:mod:`hybridwalk.walk.rigid_plant` on :mod:`hybridwalk.walk.contact`,
  :mod:`hybridwalk.walk.mujoco_plant` on :mod:`hybridwalk.walk.mjcf`) under the same runtime;
  :mod:`hybridwalk.walk.physical_outputs`: its files and figures.

This stage depends on the model and on the generated files only; the analyses may read its
results, never the other way round.
"""

#: Peak memory per simulated second of a walk, in bytes, as measured for COMAN (about 220 MB at
#: 4 s, 290 MB at 24 s of ``hybridwalk simulate``): a run keeps its whole 1 kHz time series in memory
#: (state, voltages, forces, plan), then the CSV, npz and figures made from it.
SIMULATION_BYTES_PER_SECOND = 3.3e6
#: The longest walk :func:`hybridwalk.walks.simulate_walk` runs (``simulate --duration``), in
#: simulated seconds: about 1.2 GB of peak memory at SIMULATION_BYTES_PER_SECOND.
MAX_DURATION_S = 300.0
#: The runtime's DS references (``ds_reference``, ``simulate --ds-reference``): the legs' average
#: (the paper's law (11)) or each leg's own (:mod:`hybridwalk.walk.controller`).
DS_REFERENCES = ("average", "per_leg")
