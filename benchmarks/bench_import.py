"""Benchmark of ``hybridwalk import-urdf``: the time to read a robot's URDF and lump it into a
sagittal model file, per shipped robot, beside Pinocchio's URDF parser in the same run.

    python benchmarks/bench_import.py [--repeats 5]

The robots are the shipped model files generated from a URDF: each file's header holds the exact
``hybridwalk import-urdf ...`` command that wrote it; the script parses that command with the
CLI's own parser (hybridwalk.cli.build_parser), times ``read_urdf`` (the safe XML parse) and
``import_urdf`` (selecting the pitch joints, locking the rest, lumping bodies, writing the TOML
text), checks the text is the shipped file's body (as tests/test_model_urdf_import.py does) and
times ``pinocchio.buildModelFromUrdf`` on the same file (the 3D model, no lumping) as the
baseline. Best of ``--repeats`` runs each. The table goes to benchmarks/results/bench_import.md.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table, ratio  # noqa: E402
from hybridwalk.cli import build_parser  # noqa: E402
from hybridwalk.commands import import_options  # noqa: E402
from hybridwalk.model.drive_table import load_drive_table  # noqa: E402
from hybridwalk.model.urdf_import import import_urdf  # noqa: E402
from hybridwalk.model.urdf_tree import read_urdf  # noqa: E402

MODELS = ROOT / "hybridwalk" / "data" / "models"


def import_command(model_file: Path) -> list[str] | None:
    """The ``import-urdf`` arguments in a model file's header, or None (not generated from a URDF)."""
    lines = [ln[1:].strip() for ln in model_file.read_text(encoding="utf-8").splitlines() if ln.startswith("#")]
    for i, ln in enumerate(lines):
        if ln.startswith("hybridwalk import-urdf "):
            text = ln
            while text.endswith("\\"):
                i += 1
                text = text[:-1] + " " + lines[i]
            return shlex.split(text)[1:]
    return None


def best(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    import pinocchio

    run = Run("bench_import", ("pin", "defusedxml"))
    rows = []
    for model_file in sorted(MODELS.glob("*.toml")):
        argv = import_command(model_file)
        if argv is None:
            continue
        a = build_parser().parse_args(argv)
        urdf, table = ROOT / a.urdf, load_drive_table(ROOT / a.drives)
        options = import_options(a)
        text = import_urdf(read_urdf(urdf), table, options).text
        if not model_file.read_text(encoding="utf-8").endswith(text):
            raise SystemExit(f"{model_file.name}: the import does not give the shipped file")
        t_read = best(lambda: read_urdf(urdf), args.repeats)
        tree = read_urdf(urdf)
        t_lump = best(lambda: import_urdf(tree, table, options), args.repeats)
        t_pin = best(lambda: pinocchio.buildModelFromUrdf(str(urdf)), args.repeats)
        total = t_read + t_lump
        rows.append((model_file.stem, f"{urdf.stat().st_size / 1024:.0f} kB", f"{t_read * 1e3:.1f} ms",
                     f"{t_lump * 1e3:.1f} ms", f"{total * 1e3:.1f} ms", f"{t_pin * 1e3:.1f} ms", ratio(total, t_pin)))
        print(rows[-1], flush=True)
    run.write([Table(f"import-urdf per shipped robot (best of {args.repeats}); ratio: to Pinocchio's URDF parser, "
                     "same run", ("robot", "URDF", "read (safe XML)", "select, lock, lump, write", "import total",
                                  "pinocchio.buildModelFromUrdf", "ratio"), rows,
                     notes=("Each import is checked to give the shipped model file before it is timed.",))])


if __name__ == "__main__":
    main()
