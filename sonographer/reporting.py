"""JSON reports and safe output files.

Every result the CLI produces is also written as a JSON report.  Files are written atomically (a
temporary file in the same folder, then a rename) so that an interrupted run never leaves a truncated
file behind, and :func:`check_output_path` refuses to write over an input of the same run.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from sonographer.errors import SonographerError


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays, tuples and paths made JSON types; NaN and inf become None."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


def give_default_file_mode(tmp: str | os.PathLike) -> None:
    """Sets a temporary file (``tempfile.mkstemp`` makes it 0600) to the mode ``open`` would have given it:
    0666 less the process's umask, so that an atomically written output is as readable as any other."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Writes ``data`` to ``path`` atomically, creating parent folders; returns the path.  The file gets the
    usual mode (0666 less the umask), not the temporary file's 0600."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as error:
        raise SonographerError(f"cannot write {path}: {error.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        give_default_file_mode(tmp)
        os.replace(tmp, path)
    except OSError as error:  # e.g. ``path`` is a folder, or the disk is full
        Path(tmp).unlink(missing_ok=True)
        raise SonographerError(f"cannot write {path}: {error.strerror or error}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_report(path: str | os.PathLike, report: dict[str, Any]) -> Path:
    """Writes ``report`` as indented JSON (NaN and inf become null) atomically."""
    text = json.dumps(to_jsonable(report), indent=2, sort_keys=False) + "\n"
    return atomic_write_bytes(path, text.encode())


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (the folder a new file or folder would be made in)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_writable_location(path: str | os.PathLike, flag: str = "output") -> None:
    """Raises :class:`SonographerError` unless a file or folder can be written at ``path``: its parent exists or
    can be made (the nearest existing ancestor is a folder) and that folder is writable."""
    path = Path(path)
    base = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not base.is_dir():
        raise SonographerError(f"{flag} {path}: {base} is a file, so no folder can be made there; choose another path")
    if not os.access(base, os.W_OK | os.X_OK):
        raise SonographerError(f"{flag} {path}: folder {base} is not writable; choose another path")


def _same_path(a: Path, b: Path) -> bool:
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def _inside(path: Path, folder: Path) -> bool:
    """True when the existing ``path`` lies anywhere below the existing folder ``folder`` (links resolved)."""
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
    except ValueError:
        return False
    return True


def check_output_path(output: str | os.PathLike, inputs: Iterable[str | os.PathLike] = (),
                      suffixes: Sequence[str] | None = None, flag: str = "output") -> Path:
    """Returns ``output`` as a Path after checking, before any work starts, that it is safe to write.

    Refused (:class:`SonographerError`): ``output`` is one of ``inputs`` (same file, also through links or
    other spellings), or an existing file inside a folder named in ``inputs`` (every file of an input
    folder is an input); ``output`` is an existing folder; its parent cannot be made or is not writable;
    its name does not end in one of ``suffixes`` (when given, e.g. ``(".json",)``).  ``inputs`` may also
    name other outputs of the same run that do not exist yet (compared by path).  ``flag`` names the
    option in messages (e.g. ``"--report"``).
    """
    output = Path(output)
    for candidate in inputs:
        candidate = Path(candidate)
        if _same_path(candidate, output):
            raise SonographerError(f"{flag} {output} is also an input; choose another output path")
        if candidate.is_dir() and output.is_file() and _inside(output, candidate):
            raise SonographerError(f"{flag} {output} is a file inside the input folder {candidate}; "
                                   "choose an output path outside the inputs")
    if output.exists() and output.is_dir():
        raise SonographerError(f"{flag} {output} is a folder; give a file path")
    if suffixes and not any(output.name.lower().endswith(s.lower()) for s in suffixes):
        raise SonographerError(f"{flag} {output}: give a file name ending in {' or '.join(suffixes)}")
    check_writable_location(output, flag)
    return output


def check_distinct_inputs(paths: Sequence[str | os.PathLike], flag: str = "--demos") -> None:
    """Raises :class:`SonographerError` when two of ``paths`` name the same file or folder (also through
    links or other spellings), or one names a file inside a folder another names: every input would be
    used twice."""
    seen: list[tuple[Path, Path]] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            continue  # the loader names a missing input
        real = Path(os.path.realpath(path))
        for other_raw, other in seen:
            if real == other:
                raise SonographerError(f"{flag} names {other_raw} and {path}, the same "
                                       f"{'folder' if real.is_dir() else 'file'}; give each input once")
            for outer, inner, outer_raw, inner_raw in ((other, real, other_raw, path), (real, other, path, other_raw)):
                if outer.is_dir() and inner.is_file() and inner.parent == outer:  # folders are read flat
                    raise SonographerError(f"{flag} names {inner_raw}, which is inside {outer_raw} that it "
                                           "also names; give each input once")
        seen.append((path, real))


RUNS_ENV = "SONOGRAPHER_RUNS"
"""Environment variable naming the folder under which commands create their default output folders."""


def default_run_folder(command: str, now: float | None = None) -> Path:
    """A new, not yet existing folder ``<runs>/<command>-YYYYmmdd-HHMMSS[-k]`` for a command's outputs.

    ``<runs>`` is ``$SONOGRAPHER_RUNS`` or ``~/sonographer-runs``: outside any source tree, so results are
    never written into the repository by default, and a fresh name per run, so an earlier run's files are
    never overwritten.  ``now`` (seconds since the epoch) fixes the time stamp; the folder is not created.
    """
    import time

    root = Path(os.environ.get(RUNS_ENV) or "~/sonographer-runs").expanduser()
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(time.time() if now is None else now))
    folder, k = root / f"{command}-{stamp}", 1
    while folder.exists():
        k += 1
        folder = root / f"{command}-{stamp}-{k}"
    return folder
