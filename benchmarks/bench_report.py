"""Benchmark of ``make report`` (the main job, issue 12): its stages two at a time (``make report``,
``make -j2``) against the same stages one at a time (``make report-stages``), in the same run.

    python benchmarks/bench_report.py [--cold] [--model coman]

Both runs go to a copy of the committed ``certificates/`` (``make ... OUT=<copy>``), so the tree is
not touched: an *unchanged re-run* (every SDP answer in the cache is re-verified, nothing solved,
the walks and the parameter box run again). ``--cold`` adds one run into an empty folder (no
cache, no previous certificate: every SDP solved; minutes). After each run the copy's
certificate.json, robust.json and report.md must equal the committed ones byte for byte, the
output folder's path read as ``certificates`` (checked before anything is written). Targets of
the issue: cold under 60 s, an unchanged re-run under 15 s. The table goes to
benchmarks/results/bench_report.md.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table, ratio  # noqa: E402

#: The files a run must reproduce byte for byte (relative to the output folder, per model).
SAME = ("certificate.json", "robust.json", "report.md")


def _make(target: str, out: Path, model: str) -> float:
    """Wall seconds of ``make <target> OUT=out MODEL=model`` in the checkout (its output to a log)."""
    log = out.parent / f"{out.name}.log"
    t0 = time.perf_counter()
    with log.open("w") as f:
        done = subprocess.run(["make", "--no-print-directory", target, f"OUT={out}", f"MODEL={model}"], cwd=ROOT,
                              stdout=f, stderr=subprocess.STDOUT)
    seconds = time.perf_counter() - t0
    if done.returncode:
        raise SystemExit(f"make {target} failed (exit {done.returncode}); its output: {log}")
    return seconds


def _check_same(out: Path, model: str) -> None:
    """The run's files equal the committed ones, byte for byte once the output folder's path is
    read as ``certificates`` (certificate.json names the compared gain file by its path)."""
    for name in SAME:
        committed, produced = ROOT / "certificates" / model / name, out / model / name
        data = produced.read_bytes().replace(f"{out}/".encode(), b"certificates/")
        if committed.exists() and committed.read_bytes() != data:
            raise SystemExit(f"{produced} differs from the committed {committed}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="also one run into an empty folder (every SDP solved)")
    ap.add_argument("--model", default="coman")
    args = ap.parse_args()
    run = Run("bench_report", ("numpy", "cvxpy", "clarabel", "mujoco"))
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        runs = [("make report (stages two at a time, -j2)", "report", True),
                ("make report-stages (one at a time; baseline)", "report-stages", True)]
        if args.cold:
            runs.append(("make report, cold (empty folder)", "report", False))
        for k, (label, target, warm) in enumerate(runs):
            out = Path(tmp) / f"out{k}"
            if warm:
                shutil.copytree(ROOT / "certificates", out, symlinks=True)
            else:
                out.mkdir()
            seconds = _make(target, out, args.model)
            _check_same(out, args.model)
            rows.append((label, seconds, "unchanged re-run" if warm else "cold"))
            print(f"{label}: {seconds:.1f} s", flush=True)
    base = rows[1][1]
    run.write([Table(f"`make report MODEL={args.model}` ({os.cpu_count()} logical cores); ratio: to the stages one at "
                     "a time, same run",
                     ("run", "kind", "wall time", "ratio"),
                     [(label, kind, f"{t:.1f} s", ratio(t, base)) for label, t, kind in rows],
                     notes=("An unchanged re-run starts from a copy of the committed certificates/ (the SDP cache "
                            "and the previous certificate: every cached answer re-verified, nothing solved; the "
                            "per-mode bounds, the walks and the parameter box computed again). Each run reproduced "
                            f"{', '.join(SAME)} byte for byte (checked). Issue 12's targets: a cold make report under 60 s, an "
                            "unchanged re-run under 15 s.",))])


if __name__ == "__main__":
    main()
