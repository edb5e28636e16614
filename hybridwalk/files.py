"""Writing outputs so that nothing is ever half-written, nothing is written outside the output
folder, and nothing hybridwalk did not write is deleted.

* Every output path is built by :func:`output_path` from plain names (one path component each:
  model names are identifiers, :data:`hybridwalk.model.names.NAME_PATTERN`), with no symbolic
  link and no file in the way below the output folder, and checked to stay under it (both
  resolved, then compared).
* :func:`write_file` writes one file atomically (a hidden temporary file in the same folder,
  then ``os.replace``); :func:`write_directory` replaces one folder at once (staged in a hidden
  sibling folder, then swapped in by two renames). A folder is replaced only when every entry in
  it is a regular file whose name the writer recognises as its own (``recognised``); anything
  else (a foreign file, a sub-folder, a link) refuses the write and deletes nothing.
* Writers into one folder take turns (an advisory ``flock`` on the folder itself, where the OS has
  it), so concurrent runs into one folder both succeed, one after the other.
* Hidden leftovers of an interrupted run (``.<name>.hybridwalk-staging-XXXXXXXX``,
  ``.<name>.hybridwalk-old-XXXXXXXX``, ``.<name>.hybridwalk-tmp-XXXXXXXX``, and the
  ``.<name>.old`` of earlier versions) are removed by the next write of the same ``<name>``, in
  the folder being written only.

Every failure is an :class:`hybridwalk.errors.OutputError` naming the path (one line in the CLI).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable, Collection, Iterator
from contextlib import contextmanager
from pathlib import Path

from hybridwalk.errors import OptionError, OutputError

try:  # POSIX: writers into one folder take turns
    import fcntl
except ImportError:  # pragma: no cover - no advisory locks (Windows)
    fcntl = None

__all__ = ["output_path", "check_folder_option", "check_file_option", "check_replaceable", "folder_lock",
           "write_file", "write_directory", "LEFTOVER_TAGS"]

#: The tags of hybridwalk's hidden staging names, ``.<name>.hybridwalk-<tag>-XXXXXXXX``.
LEFTOVER_TAGS = ("staging", "old", "tmp")
_RANDOM = "[a-z0-9_]{8}"  # tempfile's random suffix


def _plain_name(part: str) -> str:
    """``part`` if it is one path component (not empty, ``.`` or ``..``; no separator or NUL)."""
    if (not isinstance(part, str) or part in ("", ".", "..") or "/" in part or "\0" in part
            or (os.altsep and os.altsep in part) or os.sep in part):
        raise OutputError(f"output name {part!r:.60} is not a plain file or folder name")
    return part


def output_path(out: str | Path, *parts: str) -> Path:
    """``out/parts[0]/.../parts[-1]``, refused (:class:`OutputError`) unless each part is a plain
    name, ``out`` and every existing folder on the way is a real folder (no symbolic link below
    ``out``, no file where a folder goes), and the resolved path lies under the resolved ``out``.

    >>> output_path("certificates", "coman", "certificate.json").as_posix()
    'certificates/coman/certificate.json'
    >>> output_path("certificates", "..", "x")
    Traceback (most recent call last):
    hybridwalk.errors.OutputError: output name '..' is not a plain file or folder name
    """
    base = Path(out)
    for part in parts:
        _plain_name(part)
    if base.exists() and not base.is_dir():
        raise OutputError(f"{base}: is a file, not a folder")
    at = base
    for i, part in enumerate(parts):
        at = at / part
        if at.is_symlink():
            raise OutputError(f"{at}: is a symbolic link; hybridwalk writes only into real folders below {base} "
                              "(remove the link or choose another --out)")
        if i < len(parts) - 1 and at.exists() and not at.is_dir():
            raise OutputError(f"{at}: is a file, not a folder")
    path = base.joinpath(*parts)
    root = base.resolve()
    if not path.resolve().is_relative_to(root) or (parts and path.resolve() == root):
        raise OutputError(f"{path}: leaves the output folder {base}")
    return path


def _first_existing(path: Path) -> Path:
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def check_folder_option(path: str | Path, option: str) -> Path:
    """An output-folder option (``--out``): refused (:class:`OptionError`, naming ``option``) when
    it or its nearest existing ancestor is not a folder. Nothing is created."""
    path = Path(path)
    at = _first_existing(path)
    if os.path.lexists(at) and not at.is_dir():
        raise OptionError(f"{option} {path}: {'is' if at == path else f'{at} is'} a file, not a folder")
    return path


def check_file_option(path: str | Path, option: str) -> Path:
    """An output-file option (``-o``): refused (:class:`OptionError`, naming ``option``) when it is
    a folder or when its nearest existing ancestor is not a folder. Nothing is created."""
    path = Path(path)
    if path.is_dir():
        raise OptionError(f"{option} {path}: is a folder, not a file")
    if path.name in ("", ".", ".."):
        raise OptionError(f"{option} {path}: names no file")
    at = _first_existing(path.parent)
    if os.path.lexists(at) and not at.is_dir():
        raise OptionError(f"{option} {path}: {at} is a file, not a folder")
    return path


Recognised = Callable[[str], bool] | Collection[str]


def _is_recognised(recognised: Recognised, name: str) -> bool:
    return recognised(name) if callable(recognised) else name in recognised


def check_replaceable(folder: str | Path, recognised: Recognised) -> None:
    """Refuse (:class:`OutputError`) to replace ``folder`` unless it is absent, or a real folder
    (not a symbolic link) whose every entry is a regular file with a ``recognised`` name (a
    predicate on names, or a collection of names): the files a hybridwalk writer puts there."""
    folder = Path(folder)
    if not os.path.lexists(folder):
        return
    if folder.is_symlink():
        raise OutputError(f"{folder}: is a symbolic link; hybridwalk replaces only real folders (remove the link)")
    if not folder.is_dir():
        raise OutputError(f"{folder}: is a file, not a folder; hybridwalk would replace it by a folder "
                          "(move it away)")
    with os.scandir(folder) as entries:
        foreign = sorted(e.name for e in entries
                         if not (e.is_file(follow_symlinks=False) and _is_recognised(recognised, e.name)))
    if foreign:
        names = ", ".join(f"{n!r:.60}" for n in foreign[:3]) + (" ..." if len(foreign) > 3 else "")
        raise OutputError(f"{folder}: holds {len(foreign)} entr{'y' if len(foreign) == 1 else 'ies'} hybridwalk did "
                          f"not write ({names}); refusing to replace the folder (move them away or choose "
                          "another --out)")


@contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``folder`` itself (``flock``; released on exit, also when
    the process dies): writers into one folder take turns. A no-op where there is no ``fcntl``."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _leftover(name: str, tags: tuple[str, ...]) -> re.Pattern:
    return re.compile(rf"\.{re.escape(name)}\.hybridwalk-({'|'.join(tags)})-{_RANDOM}")


def _clean_leftovers(parent: Path, name: str, tags: tuple[str, ...], *, legacy: bool = False) -> None:
    """Remove hybridwalk's own hidden leftovers of ``name`` in ``parent`` (call with the lock held)."""
    pattern = _leftover(name, tags)
    with os.scandir(parent) as entries:
        for e in entries:
            if not (pattern.fullmatch(e.name) or (legacy and e.name == f".{name}.old")) or e.is_symlink():
                continue
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path, ignore_errors=True)
            else:
                Path(e.path).unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _mkdirs(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{_first_existing(folder)}: is a file, not a folder") from None


def write_file(path: str | Path, data: bytes | str) -> Path:
    """Write one file atomically (a hidden temporary file in the same folder, then ``os.replace``).
    Refused when ``path`` is a folder; a symbolic link at ``path`` is replaced, never followed."""
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        raise OutputError(f"{path}: is a folder, not a file")
    try:
        _mkdirs(path.parent)
        with folder_lock(path.parent):
            _clean_leftovers(path.parent, path.name, ("tmp",))
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.hybridwalk-tmp-", dir=path.parent)
            try:
                os.chmod(tmp, 0o666 & ~_umask())
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data.encode() if isinstance(data, str) else data)
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    return path


def write_directory(out_dir: str | Path, files: dict[str, bytes], recognised: Recognised = ()) -> list[Path]:
    """Replace ``out_dir`` by a folder holding exactly ``files`` (staged in a hidden sibling, then
    swapped in). An existing ``out_dir`` must pass :func:`check_replaceable` with the names of
    ``files`` and ``recognised`` (the other names this writer may have written there before)."""
    out_dir = Path(out_dir)
    name, parent = _plain_name(out_dir.name), out_dir.parent
    for file_name in files:
        _plain_name(file_name)

    def own(entry: str) -> bool:
        return entry in files or _is_recognised(recognised, entry)
    try:
        _mkdirs(parent)
        with folder_lock(parent):
            _clean_leftovers(parent, name, ("staging", "old"), legacy=True)
            check_replaceable(out_dir, own)
            staging = Path(tempfile.mkdtemp(prefix=f".{name}.hybridwalk-staging-", dir=parent))
            try:
                os.chmod(staging, 0o777 & ~_umask())
                for file_name, data in sorted(files.items()):
                    (staging / file_name).write_bytes(data)
                if os.path.lexists(out_dir):
                    old = parent / staging.name.replace("hybridwalk-staging-", "hybridwalk-old-", 1)
                    os.rename(out_dir, old)
                    try:
                        os.rename(staging, out_dir)
                    except BaseException:
                        os.rename(old, out_dir)
                        raise
                    shutil.rmtree(old, ignore_errors=True)  # what stays is cleaned by the next write
                else:
                    os.rename(staging, out_dir)
            except BaseException:
                shutil.rmtree(staging, ignore_errors=True)
                raise
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot write ({exc.strerror or exc})") from None
    return [out_dir / file_name for file_name in sorted(files)]
