"""Benchmark of the switched closed loop: real-time factor of a walk and the time of
one control step in C, each beside a baseline measured in the same run.

    python benchmarks/bench_sim.py [--duration 10] [--rounds 5] [--write-gains FILE]

* walk: plan (ZMP preview + IK), then the closed loop with the plant compiled to C
  (hybridwalk.walk.jit; the first run compiles, later runs load the cached library) and, as the
  baseline, in CasADi's virtual machine. Real-time factor = simulated seconds / loop seconds.
* physical plants (issue 13): the 10 s walk on MuJoCo and on hybridwalk's rigid-contact plant
  (hybridwalk.walk.closed_loop, shipped gains, per-leg DS reference, COMAN's drive limits) beside
  the chain plant, each after a 0.5 s warm-up run, ``--rounds`` runs each with the plants taking
  turns (this VM's speed varies between consecutive runs by up to 2x): the best and the median
  real-time factor by wall time and the best by CPU time (the issue's target: 20x for both
  physical plants);
* control step: the C step (FSM + gravity compensation + PDD, hybridwalk/c/hw_controller.c on the
  generated C, gcc -O2) timed over 10^6 steps by the driver ``hw_check bench``; baselines: the
  Python runtime's fast path (``ControllerRuntime.update``) and its dataclass API (``step``).

The gains are those of the test suite (tests/conftest.py ``stability_gains``: K1 from
lambda_min(T_S) = 150, lambda_min(T_D) = 400, K2 = 0.5, K3 = half the condition-(b) limit), since
the shipped COMAN gains are not there yet; ``--write-gains FILE`` writes them for
``hybridwalk simulate --gains FILE``. The tables go to benchmarks/results/bench_sim.md (``_results``).
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _results import Run, Table, ratio  # noqa: E402
from conftest import stability_gains  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from hybridwalk.walk.controller import ControllerRuntime, Measurement, build_c_check, c_config_text  # noqa: E402
from hybridwalk.model.gains import gains_to_toml  # noqa: E402
from hybridwalk.walk.fsm import FsmOptions
from hybridwalk.model import load_model  # noqa: E402
from hybridwalk.walk.plant import PlantOptions  # noqa: E402
from hybridwalk.walk.sim import SimOptions, simulate, summarize  # noqa: E402
from hybridwalk.walk.trajectory import WalkOptions, plan_walk  # noqa: E402


def python_step_times(runtime: ControllerRuntime, n: int = 20000) -> tuple[float, float]:
    """Seconds per Python control step: the fast path (update on bound arrays) and step()."""
    rng = np.random.default_rng(0)
    for buf in runtime.inputs:
        buf[:] = rng.uniform(-0.5, 0.5, buf.shape)
    t0 = time.perf_counter()
    for k in range(n):
        runtime.update(k * 1e-3, 90.0, 80.0)
    fast = (time.perf_counter() - t0) / n
    m = Measurement(0.0, *(rng.uniform(-0.5, 0.5, 6) for _ in range(4)), 90.0, 80.0)
    q_d = rng.uniform(-0.5, 0.5, 6)
    t0 = time.perf_counter()
    for _ in range(n // 4):
        runtime.step(m, q_d)
    full = (time.perf_counter() - t0) / (n // 4)
    return fast, full


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--write-gains", metavar="FILE", help="write the benchmark's gain file and continue")
    ap.add_argument("--rounds", type=int, default=5, help="runs of each physical plant's walk (best and median)")
    args = ap.parse_args()
    run = Run("bench_sim", ("numpy", "casadi"))

    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    gains = stability_gains(model)
    if args.write_gains:
        Path(args.write_gains).write_text(gains_to_toml(gains, header="Gains of benchmarks/bench_sim.py and the "
                                                        "test suite (tests/conftest.py stability_gains)."))
        print(f"wrote {args.write_gains}")

    t0 = time.perf_counter()
    walk = plan_walk(artifacts, WalkOptions.for_duration(args.duration))
    t_plan = time.perf_counter() - t0
    print(f"walk: {walk.options.n_steps} steps, {walk.options.duration:.2f} s; planning {t_plan:.2f} s")

    rows = []
    for label, compiled in (("plant compiled to C (hybridwalk.walk.jit)", True), ("plant in CasADi's VM (baseline)", False)):
        r = simulate(artifacts, gains, walk, SimOptions(plant=PlantOptions(compile=compiled)))
        s = summarize(r, walk, model)
        rows.append((label, s))
        print(f"  {label:40s} real-time factor {s['real_time_factor']:6.1f}  (loop {s['wall_seconds']:.2f} s, "
              f"setup {s['setup_seconds']:.2f} s, {s['status']}, {len(s['mode_sequence'])} phases)")
    s = rows[0][1]
    print(f"  modes: {' '.join(m.upper() for m in s['mode_sequence'])}")
    for m, d in s["phase_durations"].items():
        if d["count"]:
            print(f"  {m.upper():3s} x{d['count']}: mean {d['mean']:.3f} s, min {d['min']:.3f} s, max {d['max']:.3f} s")
    te = s["tracking_error_rad"]
    print(f"  tracking error: active mode max {te['active_mode_max']:.4f} rad; physical max "
          f"{max(te['physical_max'].values()):.4f} rad, rms {max(te['physical_rms'].values()):.4f} rad; "
          f"CoM max {s['com_error_m']['max']:.4f} m; max |u| {s['voltage']['max_abs_V']:.1f} V")

    # The physical plants (issue 13's benchmark): the whole robot on MuJoCo and on hybridwalk's
    # rigid-contact plant (compiled), shipped gains, per-leg DS reference (the paper's average falls on
    # both), COMAN's drive limits; beside the chain plant with the same gains and limits.
    from hybridwalk.model.drives import shipped_drive_limits
    from hybridwalk.model.gains import load_gains
    from hybridwalk.walks import PHYSICAL_PLANTS
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, summarize_physical

    shipped, drives = load_gains(None, model), shipped_drive_limits(model)
    options = PhysicalOptions(drives=drives, ds_reference="per_leg")
    plants = {name: factory(model) for name, factory in PHYSICAL_PLANTS.items()}
    for plant in plants.values():   # compiles, warms caches
        simulate_physical(artifacts, shipped, walk, plant, dataclasses.replace(options, t_end=0.5))

    def chain_run() -> tuple[float, float, str, int]:
        c = summarize(simulate(artifacts, shipped, walk, SimOptions(plant=PlantOptions(compile=True), drives=drives,
                                                                    ds_reference="per_leg")), walk, model)
        return c["real_time_factor"], c["real_time_factor"], c["status"], len(c["mode_sequence"])

    def physical_run(name: str) -> tuple[float, float, str, int]:
        ps = summarize_physical(simulate_physical(artifacts, shipped, walk, plants[name], options), walk,
                                plants[name].biped, model)
        return ps["real_time_factor"], ps["real_time_factor_cpu"], ps["status"], len(ps["mode_sequence"])

    # the machine is noisy (a shared VM: one plant's factor varied 13-28x between consecutive runs):
    # each plant's 10 s walk runs args.rounds times, the plants taking turns; best and median reported
    labels = {"chain plant, compiled (baseline)": chain_run} | {name: (lambda n=name: physical_run(n)) for name in plants}
    runs: dict[str, list[tuple[float, float, str, int]]] = {label: [] for label in labels}
    for _ in range(args.rounds):
        for label, go in labels.items():
            runs[label].append(go())
    physical_rows = []
    for label, rs in runs.items():
        rtf, cpu = [r[0] for r in rs], [r[1] for r in rs]
        physical_rows.append((label, max(rtf), float(np.median(rtf)), max(cpu), rs[-1][2], rs[-1][3]))
        print(f"  {label:34s} real-time factor best {max(rtf):6.1f}, median {np.median(rtf):6.1f} "
              f"(best {max(cpu):.1f} by CPU), {rs[-1][2]}, {rs[-1][3]} phases")

    fsm = FsmOptions.from_weight(17.65 * 9.81)
    runtime = ControllerRuntime(artifacts, gains, fsm)
    fast, full = python_step_times(runtime)
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c_check(artifacts, tmp)
        sample = " ".join(["0.0", "90.0", "80.0"] + ["0.1"] * 36)  # t F_L F_R q_d dq_d q theta dq dtheta
        done = subprocess.run([str(exe), "bench", "1000000"], input=c_config_text(runtime) + sample + "\n",
                              capture_output=True, text=True, check=True)
    c_ns = float(done.stdout.split()[0])
    print("control step (FSM + gravity compensation + PDD, one sample):")
    print(f"  C, gcc -O2 (hw_check bench, 10^6 steps)   {c_ns:8.1f} ns")
    print(f"  Python runtime, update() on bound arrays  {fast * 1e9:8.1f} ns  (baseline)")
    print(f"  Python runtime, step(Measurement)         {full * 1e9:8.1f} ns  (baseline)")

    vm_factor = rows[1][1]["real_time_factor"]  # the baseline: the plant in CasADi's VM
    walk_rows = [(label, f"{s['real_time_factor']:.1f}", ratio(s["real_time_factor"], vm_factor),
                  f"{s['wall_seconds']:.2f} s", f"{s['setup_seconds']:.2f} s", s["status"])
                 for label, s in rows]
    step_rows = [(label, f"{t:.1f} ns", ratio(t, c_ns)) for label, t in
                 (("C, gcc -O2 (hw_check bench, 10^6 steps)", c_ns), ("Python runtime, update() on bound arrays", fast * 1e9),
                  ("Python runtime, step(Measurement)", full * 1e9))]
    run.write([
        Table(f"Walk of {walk.options.duration:.2f} s ({walk.options.n_steps} steps; planning {t_plan:.2f} s); "
              f"ratio: real-time factor to the VM's, same run",
              ("plant", "real-time factor", "ratio", "loop", "set-up", "status"), walk_rows),
        Table("One control step (FSM + gravity compensation + PDD, one sample); ratio: to the C step, same run",
              ("implementation", "time per step", "ratio"), step_rows),
        Table(f"Walk of {walk.options.duration:.2f} s on the physical plants (shipped gains, per-leg DS reference, "
              f"COMAN's drive limits; target: 20x real time), {args.rounds} runs each, the plants taking turns; "
              "ratio: best real-time factor to the chain plant's best, same run",
              ("plant", "real-time factor, best", "median", "by CPU time, best", "ratio", "status", "phases"),
              [(label, f"{best:.1f}", f"{median:.1f}", f"{cpu:.1f}", ratio(best, physical_rows[0][1]), status, str(n))
               for label, best, median, cpu, status, n in physical_rows]),
    ])
    return 0


if __name__ == "__main__":
    sys.exit(main())
