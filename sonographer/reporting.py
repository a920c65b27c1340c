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
from typing import Any, Iterable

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


def check_output_path(output: str | os.PathLike, inputs: Iterable[str | os.PathLike] = ()) -> Path:
    """Returns ``output`` as a Path after checking it is not one of ``inputs`` (never lose user data).

    ``inputs`` may also name other outputs of the same run that do not exist yet (compared by path).
    """
    output = Path(output)
    for candidate in inputs:
        candidate = Path(candidate)
        if candidate.exists() and output.exists():
            same = os.path.samefile(candidate, output)
        else:  # not written yet (e.g. another output of the same run): compare the paths
            same = candidate.resolve() == output.resolve()
        if same:
            raise SonographerError(f"output {output} is also an input; choose another output path")
    if output.exists() and output.is_dir():
        raise SonographerError(f"output {output} is a folder; give a file path")
    return output
