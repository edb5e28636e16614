"""Skipping a deterministic stage of ``make report`` on an unchanged tree, soundly and visibly.

    python hybridwalk/stamps.py --stamp STAMP --inputs PATH... --outputs PATH... [--record-status N] -- COMMAND...

A *stamp* (a small JSON file) records, for one run of ``COMMAND`` that finished with a recorded
exit status, the SHA-256 digest of everything the stage reads (``inputs``) and of everything it
wrote (``outputs``). The next call runs ``COMMAND`` again unless **both** digests are unchanged:

* the input digest covers the command line itself (its program by name: the program's folder is
  the virtual environment's, identified by what follows), the source of the ``hybridwalk`` package that
  is imported (every file under its folder except ``__pycache__``, so a changed module, model
  file, gain file, parameter box or C source re-runs every stage), ``pyproject.toml`` beside it,
  the Python version, the name and version of every installed distribution (its ``.dist-info`` folder) (a new numpy or
  MuJoCo re-runs the walks), the ``HYBRIDWALK_*`` environment variables, and the files named by
  ``--inputs`` (each file's content, each folder's files recursively, a missing path as missing);
* the output digest covers the files named by ``--outputs`` in the same way, so a deleted,
  edited or planted output (a tampered ``summary.json``) makes the stage run again: an output is
  regenerated, never trusted because a stamp exists.

A skipped stage prints one line saying so and exits with the status the recorded run had (the
walks with the paper's DS reference exit 1 by design). The stamp is removed before the command
runs and written (atomically) only after it finished with status 0 or a ``--record-status``, so
an interrupted or failed run leaves no stamp. The stamp is a shortcut for work whose result is a
deterministic function of its inputs (derive, the walks, the parameter box, the switched tuning,
the report); ``make report`` never stamps ``certify``, whose re-verification of every cached
answer is the point of running it. ``make report SKIP=no`` runs every stage.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = ["tree_digest", "input_digest", "stamp_matches", "run_stamped", "main"]

#: The stamp file's format version (a stamp of another version never matches).
STAMP_FORMAT = 1
PACKAGE = Path(__file__).resolve().parent


def _files(path: Path) -> Iterable[Path]:
    if path.is_dir():
        for root, dirs, names in os.walk(path):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            yield from (Path(root) / n for n in sorted(names))
    else:
        yield path


def tree_digest(paths: Iterable[str | Path], *, exclude: Sequence[str] = (), base: Path | None = None) -> str:
    """SHA-256 over the files under ``paths`` (each file: its path and its content; a missing path
    is recorded as missing), in a fixed order; files whose name matches a glob of ``exclude`` are
    left out (``__pycache__`` folders always). Paths are recorded as given, or relative to
    ``base`` when it is given (so a copy of the tree elsewhere has the same digest)."""
    h = hashlib.sha256()
    for top in paths:
        top = Path(top)
        if not top.exists():
            h.update(b"missing\0" + str(top).encode() + b"\0")
            continue
        for f in _files(top):
            if any(f.match(pattern) for pattern in exclude):
                continue
            h.update(b"file\0" + str(f.relative_to(base) if base else f).encode() + b"\0")
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def input_digest(command: Sequence[str], inputs: Iterable[str | Path], *, exclude: Sequence[str] = ()) -> str:
    """The digest of what a stage reads (see the module's docstring): the command line, the
    package's source, pyproject.toml, Python, the installed distributions, HYBRIDWALK_* and ``inputs``."""
    dists = sorted(p.name for entry in sys.path if os.path.isdir(entry) for p in os.scandir(entry)
                   if p.name.endswith(".dist-info"))              # <name>-<version>.dist-info
    env = sorted(f"{k}={v}" for k, v in os.environ.items() if k.startswith("HYBRIDWALK_"))
    # the program by its name (the package's source and the distributions identify what runs)
    command = [Path(command[0]).name, *command[1:]] if command else []
    context = json.dumps({"command": command, "python": sys.version, "distributions": dists, "env": env})
    h = hashlib.sha256(context.encode())
    h.update(tree_digest([PACKAGE, PACKAGE.parent / "pyproject.toml"], base=PACKAGE.parent).encode())
    h.update(tree_digest(inputs, exclude=exclude).encode())
    return h.hexdigest()


def _read_stamp(stamp: Path) -> dict | None:
    try:
        record = json.loads(stamp.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and record.get("format") == STAMP_FORMAT else None


def stamp_matches(stamp: Path, inputs_digest: str, outputs: Iterable[str | Path], *,
                  exclude: Sequence[str] = ()) -> int | None:
    """The recorded exit status when ``stamp`` holds ``inputs_digest`` and the digest of
    ``outputs`` as they are now (``exclude`` left out), else None (the stage must run)."""
    record = _read_stamp(stamp)
    if record is None or record.get("inputs") != inputs_digest or not isinstance(record.get("status"), int):
        return None
    return record["status"] if record.get("outputs") == tree_digest(outputs, exclude=exclude) else None


def run_stamped(stamp: str | Path, command: Sequence[str], inputs: Sequence[str | Path],
                outputs: Sequence[str | Path], *, record_status: Iterable[int] = (),
                exclude: Sequence[str] = (), not_inputs: Sequence[str] = ()) -> int:
    """Run ``command`` unless ``stamp`` matches (:func:`stamp_matches`); returns its exit status
    (the recorded one when skipped). ``exclude``: globs of file names left out of ``inputs`` and
    ``outputs`` (a side file such as certify's timings.json, written anew by every run);
    ``not_inputs``: globs left out of ``inputs`` only (the stage's own outputs in a folder it reads)."""
    stamp = Path(stamp)
    digest = input_digest(command, inputs, exclude=(*exclude, *not_inputs))
    status = stamp_matches(stamp, digest, outputs, exclude=exclude)
    if status is not None:
        print(f"skipped (inputs and outputs unchanged since {stamp}; SKIP=no runs it): {' '.join(command)}",
              flush=True)
        return status
    stamp.unlink(missing_ok=True)
    status = subprocess.run(list(command)).returncode
    if status == 0 or status in set(record_status):
        stamp.parent.mkdir(parents=True, exist_ok=True)
        record = {"format": STAMP_FORMAT, "command": list(command), "inputs": digest,
                  "outputs": tree_digest(outputs, exclude=exclude), "status": status}
        tmp = stamp.with_name(f".{stamp.name}.tmp")
        tmp.write_text(json.dumps(record, indent=1) + "\n")
        os.replace(tmp, stamp)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--" not in argv:
        raise SystemExit("usage: python hybridwalk/stamps.py --stamp FILE [--inputs ...] --outputs ... -- COMMAND")
    cut = argv.index("--")
    ap = argparse.ArgumentParser(prog="hybridwalk/stamps.py", description=__doc__.splitlines()[0])
    ap.add_argument("--stamp", required=True)
    ap.add_argument("--inputs", nargs="*", default=[])
    ap.add_argument("--outputs", nargs="+", required=True)
    ap.add_argument("--exclude", nargs="*", default=[], help="globs of file names left out of the inputs and outputs")
    ap.add_argument("--not-inputs", nargs="*", default=[],
                    help="globs of file names left out of the inputs only (the stage's own outputs)")
    ap.add_argument("--record-status", type=int, action="append", default=[],
                    help="a non-zero exit status that is the stage's normal result (stamped too)")
    args = ap.parse_args(argv[:cut])
    command = argv[cut + 1:]
    if not command:
        raise SystemExit("no command after --")
    return run_stamped(args.stamp, command, args.inputs, args.outputs, record_status=args.record_status,
                       exclude=args.exclude, not_inputs=args.not_inputs)


if __name__ == "__main__":
    sys.exit(main())
