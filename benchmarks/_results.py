"""The one writer of benchmark results: each script's section of the generated benchmark page.

A script opens a :class:`Run` when it starts (the load average then, and the clock) and calls
:meth:`Run.write` with its tables when it is done: the section (the command, the machine: CPU
model, cores, load average at start and end, Python and library versions, date, commit; then the
tables, each with its times and their ratios to the baseline measured in the same run) goes to
``benchmarks/results/<script>.md``, written to a temporary name and renamed
(``hybridwalk.files.write_file``), so an interrupted run leaves the previous section whole.
:func:`page` joins the sections in the order ``make bench`` runs the scripts; docs/conf.py
includes it in docs/benchmarks.md. No figure on that page is typed by hand.
"""

from __future__ import annotations

import contextlib
import datetime
import importlib.metadata
import io
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hybridwalk.files import write_file  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: The scripts in the order ``make bench`` runs them, which is the order of the page.
ORDER = ("bench_derive", "bench_codegen", "bench_sim", "bench_bound", "bench_switched", "bench_import", "bench_campaign", "bench_report", "bench_tube", "study_tube", "study_funnel", "study_switch", "study_through", "study_jump", "study_feedforward")
PLACEHOLDER = ("*No results yet: `benchmarks/results/` holds no section. Run the scripts above "
               "(`make bench`) to measure on your machine.*\n")


@dataclass(frozen=True)
class Table:
    """One table of a section: a caption, the column names and the rows (cells as text). Each
    timing table has the time and its ratio to the same run's baseline in columns of their own."""

    caption: str
    columns: Sequence[str]
    rows: Sequence[Sequence[str]]
    notes: Sequence[str] = ()

    def markdown(self) -> str:
        if any(len(r) != len(self.columns) for r in self.rows):
            raise ValueError(f"table {self.caption!r}: a row has not {len(self.columns)} cells")
        cell = lambda v: str(v).replace("|", "\\|").replace("\n", " ")  # noqa: E731
        lines = [f"**{self.caption}**", "", "| " + " | ".join(map(cell, self.columns)) + " |",
                 "|" + "|".join(" --- " for _ in self.columns) + "|"]
        lines += ["| " + " | ".join(map(cell, r)) + " |" for r in self.rows]
        if self.notes:
            lines += [""] + [f"{n}" for n in self.notes]
        return "\n".join(lines) + "\n"


def cpu_model() -> str:
    """The processor's model name (/proc/cpuinfo on Linux, else what ``platform`` knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def load_average() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover - no load average (Windows)
        return "unknown"


def version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def commit() -> str:
    """The checkout's short commit, with ``+ changes`` when the work tree differs from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout
    try:
        head = git("rev-parse", "--short", "HEAD").strip()
        return head + (" + changes" if git("status", "--porcelain", "--untracked-files=no").strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


@dataclass
class Run:
    """One run of a benchmark script: ``script`` (its file stem), the distributions whose versions
    matter to it, and the command line (``sys.argv`` by default)."""

    script: str
    libraries: Sequence[str] = ()
    argv: Sequence[str] = field(default_factory=lambda: list(sys.argv[1:]))
    load_at_start: str = field(default_factory=load_average)
    started: float = field(default_factory=time.perf_counter)
    date: str = field(default_factory=lambda: datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"))

    def section(self, tables: Sequence[Table], text: str = "") -> str:
        """The Markdown section: heading, command, machine, then the tables (and ``text``, printed
        output kept verbatim, when given)."""
        command = " ".join(["python", f"benchmarks/{self.script}.py", *map(shlex.quote, self.argv)])
        libraries = ", ".join(f"{d} {version(d)}" for d in self.libraries) or "-"
        machine = Table("Machine", ("", ""), [
            ("CPU", f"{cpu_model()}, {os.cpu_count()} logical cores"),
            ("load average (1 / 5 / 15 min)", f"{self.load_at_start} at start, {load_average()} at end"),
            ("Python", f"{platform.python_implementation()} {platform.python_version()} ({platform.system()} "
                       f"{platform.machine()})"),
            ("libraries", libraries),
            ("date, commit", f"{self.date}, {commit()}"),
            ("run time", f"{time.perf_counter() - self.started:.0f} s"),
        ])
        out = [f"### `{self.script}.py`", "",
               f"Written by `{command}`; rerun it to replace this section (do not edit).", "",
               machine.markdown()]
        out += [t.markdown() for t in tables]
        if text:
            out += ["```text", text.rstrip("\n"), "```", ""]
        return "\n".join(out)

    def write(self, tables: Sequence[Table], text: str = "", directory: Path = RESULTS) -> Path:
        """Write the section to ``directory/<script>.md`` atomically; returns the path."""
        path = write_file(Path(directory) / f"{self.script}.md", self.section(tables, text))
        print(f"{self.script}: results written to {path}")
        return path

    @contextlib.contextmanager
    def recording(self, directory: Path = RESULTS) -> Iterator[None]:
        """For a script that prints its tables: what it prints inside the block (still printed)
        becomes the section's text, written when the block ends without an exception."""
        printed = io.StringIO()
        stdout = sys.stdout

        class Tee(io.TextIOBase):
            def write(self, s: str) -> int:
                printed.write(s)
                return stdout.write(s)

            def flush(self) -> None:
                stdout.flush()
        sys.stdout = Tee()
        try:
            yield
        finally:
            sys.stdout = stdout
        self.write([], printed.getvalue(), directory)


def page(directory: Path = RESULTS) -> str:
    """Every section in ``directory``, in :data:`ORDER` (others after, by name); the placeholder
    when there is none."""
    files = {p.stem: p for p in Path(directory).glob("*.md")} if Path(directory).is_dir() else {}
    names = [n for n in ORDER if n in files] + sorted(set(files) - set(ORDER))
    return "\n".join(files[n].read_text() for n in names) if names else PLACEHOLDER


def ratio(value: float, baseline: float) -> str:
    """``value / baseline`` as a cell, e.g. ``0.082x``."""
    return f"{value / baseline:.3g}x" if baseline else "-"
