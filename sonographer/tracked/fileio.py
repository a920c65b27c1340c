"""Low-level MetaImage (.mha/.mhd) and NRRD (.nrrd) reading and writing for images and PLUS sequences.

Both formats are a text header followed by the voxel data (raw or zlib/gzip-compressed).  This module
knows nothing about tracking: it returns and takes the header as an ordered ``dict[str, str]`` (field
name -> text value, in file order) and the data as a numpy array indexed like
``SimpleITK.GetArrayFromImage`` (the last header dimension first, e.g. [frame, row, col]).

Every problem with a file raises :class:`sonographer.errors.DataError` naming the file and what is
wrong (truncated data, corrupt compression, a missing or malformed header field).  Writers build the
whole file in memory and write it atomically, so an existing file is never left half-written.
"""

from __future__ import annotations

import gzip
import os
import zlib
from pathlib import Path

import numpy as np

from sonographer.errors import DataError
from sonographer.reporting import atomic_write_bytes

MET_TYPES: dict[str, np.dtype] = {
    "MET_UCHAR": np.dtype(np.uint8), "MET_CHAR": np.dtype(np.int8),
    "MET_USHORT": np.dtype(np.uint16), "MET_SHORT": np.dtype(np.int16),
    "MET_UINT": np.dtype(np.uint32), "MET_INT": np.dtype(np.int32),
    "MET_FLOAT": np.dtype(np.float32), "MET_DOUBLE": np.dtype(np.float64),
}
"""MetaImage ElementType names and the numpy dtypes they hold (little-endian on disk)."""

NRRD_TYPES: dict[str, np.dtype] = {
    "uchar": np.dtype(np.uint8), "unsigned char": np.dtype(np.uint8), "uint8": np.dtype(np.uint8),
    "uint8_t": np.dtype(np.uint8), "signed char": np.dtype(np.int8), "int8": np.dtype(np.int8),
    "int8_t": np.dtype(np.int8), "char": np.dtype(np.int8),
    "ushort": np.dtype(np.uint16), "unsigned short": np.dtype(np.uint16), "uint16": np.dtype(np.uint16),
    "uint16_t": np.dtype(np.uint16), "short": np.dtype(np.int16), "int16": np.dtype(np.int16),
    "int16_t": np.dtype(np.int16), "uint": np.dtype(np.uint32), "uint32": np.dtype(np.uint32),
    "unsigned int": np.dtype(np.uint32), "int": np.dtype(np.int32), "int32": np.dtype(np.int32),
    "float": np.dtype(np.float32), "double": np.dtype(np.float64),
}
"""NRRD ``type`` names and their numpy dtypes."""


def _met_type_name(dtype: np.dtype) -> str:
    for name, candidate in MET_TYPES.items():
        if candidate == dtype:
            return name
    raise DataError(f"cannot write pixel type {dtype} to a MetaImage file")


def _nrrd_type_name(dtype: np.dtype) -> str:
    names = {np.dtype(np.uint8): "uint8", np.dtype(np.int8): "int8", np.dtype(np.uint16): "uint16",
             np.dtype(np.int16): "int16", np.dtype(np.uint32): "uint32", np.dtype(np.int32): "int32",
             np.dtype(np.float32): "float", np.dtype(np.float64): "double"}
    if np.dtype(dtype) not in names:
        raise DataError(f"cannot write pixel type {dtype} to a NRRD file")
    return names[np.dtype(dtype)]


def format_number(value: float) -> str:
    """Text for one number that reads back to the same float64 (integers without a decimal point)."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def format_numbers(values) -> str:
    """Space-separated :func:`format_number` texts."""
    return " ".join(format_number(v) for v in np.asarray(values, dtype=float).ravel())


def file_kind(path: str | os.PathLike) -> str:
    """Returns ``"mha"`` (MetaImage .mha/.mhd, incl. .igs.mha) or ``"nrrd"`` (.nrrd, .igs.nrrd, .seq.nrrd)."""
    name = Path(path).name.lower()
    if name.endswith((".mha", ".mhd")):
        return "mha"
    if name.endswith((".nrrd", ".nhdr")):
        return "nrrd"
    raise DataError(f"{path}: unknown file type; use .mha / .igs.mha or .nrrd / .igs.nrrd / .seq.nrrd")


def _read_bytes(path: Path) -> bytes:
    try:
        data = path.read_bytes()
        if not data:
            raise DataError(f"{path}: file is empty")
        return data
    except FileNotFoundError:
        raise DataError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a folder, not a file") from None
    except OSError as error:
        raise DataError(f"{path}: cannot read ({error.strerror})") from None


def _decode_header(path: Path, header: bytes) -> str:
    try:
        return header.decode("latin-1")
    except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes any byte
        raise DataError(f"{path}: header is not text") from None


def _decompress(path: Path, payload: bytes, method: str) -> bytes:
    try:
        if method == "zlib":
            # zlib stream (MetaImage); also accept gzip-wrapped streams (wbits=47 auto-detects).
            decompressor = zlib.decompressobj(47)
            data = decompressor.decompress(payload)
            if not decompressor.eof:
                raise DataError(f"{path}: compressed data is truncated (the zlib stream ends early)")
            return data
        return gzip.decompress(payload)
    except (zlib.error, OSError, EOFError) as error:
        raise DataError(f"{path}: compressed data is corrupt or truncated ({error})") from None


def _to_array(path: Path, data: bytes, dtype: np.dtype, shape: tuple[int, ...], big_endian: bool) -> np.ndarray:
    expected = int(np.prod(shape)) * dtype.itemsize
    if len(data) < expected:
        raise DataError(f"{path}: pixel data is truncated: {len(data)} bytes, expected {expected} for "
                        f"size {tuple(reversed(shape))} of {dtype}")
    if len(data) > expected:
        data = data[:expected]
    array = np.frombuffer(data, dtype=dtype.newbyteorder(">" if big_endian else "<"), count=int(np.prod(shape)))
    return array.astype(dtype, copy=True).reshape(shape)


# --------------------------------------------------------------------------------------------- MetaImage
def read_metaimage(path: str | os.PathLike) -> tuple[dict[str, str], np.ndarray]:
    """Reads a MetaImage file (.mha with local data, or .mhd with a data file beside it).

    Returns ``(header, array)``: the header fields in file order (text values) and the pixel array
    shaped ``DimSize`` reversed (e.g. [z, y, x] or [frame, row, col]).
    """
    path = Path(path)
    raw = _read_bytes(path)
    marker = raw.find(b"ElementDataFile")
    if marker < 0:
        if not raw.startswith((b"ObjectType", b"NDims")) and b"=" not in raw[:200]:
            raise DataError(f"{path}: not a MetaImage file (no 'Key = Value' header)")
        raise DataError(f"{path}: MetaImage header has no ElementDataFile field (file truncated?)")
    line_end = raw.find(b"\n", marker)
    if line_end < 0:
        raise DataError(f"{path}: MetaImage header is truncated after ElementDataFile")
    header_text = _decode_header(path, raw[:line_end])
    header: dict[str, str] = {}
    for number, line in enumerate(header_text.splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        if "=" not in line:
            raise DataError(f"{path}: header line {number} is not 'Key = Value': {line[:60]!r}")
        key, value = line.split("=", 1)
        header[key.strip()] = value.strip()
    payload = raw[line_end + 1:]

    def field(name: str) -> str:
        if name not in header:
            raise DataError(f"{path}: MetaImage header has no {name} field")
        return header[name]

    try:
        dims = [int(v) for v in field("DimSize").split()]
    except ValueError:
        raise DataError(f"{path}: DimSize {header.get('DimSize')!r} is not a list of integers") from None
    try:
        ndims = int(header.get("NDims", len(dims)))
        channels = int(header.get("ElementNumberOfChannels", "1"))
    except ValueError:
        raise DataError(f"{path}: NDims {header.get('NDims')!r} or ElementNumberOfChannels "
                        f"{header.get('ElementNumberOfChannels')!r} is not an integer") from None
    if len(dims) != ndims or any(d < 0 for d in dims):
        raise DataError(f"{path}: DimSize {dims} does not match NDims {ndims}")
    type_name = field("ElementType")
    if type_name not in MET_TYPES:
        raise DataError(f"{path}: unsupported ElementType {type_name}")
    dtype = MET_TYPES[type_name]
    shape = tuple(reversed(dims)) + ((channels,) if channels > 1 else ())
    data_file = field("ElementDataFile")
    if data_file.upper() != "LOCAL":
        payload = _read_bytes(path.parent / data_file)
    compressed = header.get("CompressedData", "False").lower() == "true"
    if compressed:
        size = header.get("CompressedDataSize")
        if size is not None:
            try:
                size_int = int(size)
            except ValueError:
                raise DataError(f"{path}: CompressedDataSize {size!r} is not an integer") from None
            if len(payload) < size_int:
                raise DataError(f"{path}: compressed data is truncated: {len(payload)} of {size_int} bytes")
            payload = payload[:size_int]
        payload = _decompress(path, payload, "zlib")
    big_endian = header.get("BinaryDataByteOrderMSB", header.get("ElementByteOrderMSB", "False")).lower() == "true"
    return header, _to_array(path, payload, dtype, shape, big_endian)


def write_metaimage(path: str | os.PathLike, array: np.ndarray, spacing: tuple[float, ...],
                    offset: tuple[float, ...], fields: dict[str, str] | None = None,
                    compress: bool = True, kinds: str | None = None) -> Path:
    """Writes ``array`` (indexed like GetArrayFromImage) as a single-file MetaImage (.mha), atomically.

    ``spacing`` and ``offset`` are per header dimension (x first), in the file's units (mm for
    volumes and PLUS sequences).  ``fields`` are extra ``Key = Value`` lines written after the
    standard ones (PLUS writes its per-frame ``Seq_Frame...`` fields there).
    """
    array = np.ascontiguousarray(array)
    dims = list(reversed(array.shape))
    payload = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
    if compress:
        payload = zlib.compress(payload, 6)
    lines = [
        "ObjectType = Image",
        f"NDims = {len(dims)}",
        "AnatomicalOrientation = RAI",
        "BinaryData = True",
        "BinaryDataByteOrderMSB = False",
        "CenterOfRotation = " + " ".join("0" for _ in dims),
        f"CompressedData = {'True' if compress else 'False'}",
    ]
    if compress:
        lines.append(f"CompressedDataSize = {len(payload)}")
    lines += [
        "DimSize = " + " ".join(str(d) for d in dims),
        "ElementSpacing = " + format_numbers(spacing),
        "ElementType = " + _met_type_name(array.dtype),
        "Offset = " + format_numbers(offset),
        "TransformMatrix = " + " ".join("1" if i == j else "0" for i in range(len(dims)) for j in range(len(dims))),
    ]
    if kinds:
        lines.append(f"Kinds = {kinds}")
    for key, value in (fields or {}).items():
        if "\n" in key or "\n" in str(value) or "=" in key:
            raise DataError(f"{path}: header field {key!r} contains a newline or '='")
        lines.append(f"{key} = {value}")
    lines.append("ElementDataFile = LOCAL")
    return atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("latin-1") + payload)


# --------------------------------------------------------------------------------------------- NRRD
def read_nrrd(path: str | os.PathLike) -> tuple[dict[str, str], dict[str, str], np.ndarray]:
    """Reads a NRRD file with attached data (``.nrrd``; ``.nhdr`` with a detached data file).

    Returns ``(fields, key_values, array)``: standard fields (``name: value``), key/value pairs
    (``key:=value``, where PLUS keeps its per-frame fields), and the array shaped ``sizes`` reversed.
    """
    path = Path(path)
    raw = _read_bytes(path)
    if not raw.startswith(b"NRRD"):
        raise DataError(f"{path}: not a NRRD file (no NRRD magic line)")
    end = raw.find(b"\n\n")
    if end < 0:
        raise DataError(f"{path}: NRRD header is truncated (no blank line before the data)")
    header_text = _decode_header(path, raw[:end])
    payload = raw[end + 2:]
    fields: dict[str, str] = {}
    key_values: dict[str, str] = {}
    for number, line in enumerate(header_text.splitlines()[1:], start=2):
        if not line or line.startswith("#"):
            continue
        if ":=" in line:
            key, value = line.split(":=", 1)
            key_values[key] = value
        elif ": " in line:
            key, value = line.split(": ", 1)
            fields[key.strip().lower()] = value.strip()
        else:
            raise DataError(f"{path}: header line {number} is neither 'field: value' nor 'key:=value'")

    def field(name: str) -> str:
        if name not in fields:
            raise DataError(f"{path}: NRRD header has no '{name}' field")
        return fields[name]

    try:
        sizes = [int(v) for v in field("sizes").split()]
    except ValueError:
        raise DataError(f"{path}: NRRD sizes {fields.get('sizes')!r} are not integers") from None
    type_name = field("type").lower()
    if type_name not in NRRD_TYPES:
        raise DataError(f"{path}: unsupported NRRD type {type_name!r}")
    dtype = NRRD_TYPES[type_name]
    encoding = field("encoding").lower()
    if "data file" in fields or "datafile" in fields:
        payload = _read_bytes(path.parent / fields.get("data file", fields.get("datafile", "")))
    if encoding in ("gzip", "gz"):
        payload = _decompress(path, payload, "gzip")
    elif encoding != "raw":
        raise DataError(f"{path}: unsupported NRRD encoding {encoding!r} (use raw or gzip)")
    big_endian = fields.get("endian", "little").lower() == "big"
    return fields, key_values, _to_array(path, payload, dtype, tuple(reversed(sizes)), big_endian)


def write_nrrd(path: str | os.PathLike, array: np.ndarray, fields: dict[str, str],
               key_values: dict[str, str] | None = None, compress: bool = True) -> Path:
    """Writes ``array`` as a NRRD file with attached data, atomically.

    ``fields`` are standard NRRD fields other than type/dimension/sizes/encoding/endian (e.g.
    ``space``, ``space directions``, ``space origin``, ``kinds``); ``key_values`` are written as
    ``key:=value`` lines.
    """
    array = np.ascontiguousarray(array)
    sizes = list(reversed(array.shape))
    payload = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
    if compress:
        payload = gzip.compress(payload, compresslevel=6, mtime=0)
    lines = ["NRRD0004", "# Complete NRRD file format specification at:",
             "# http://teem.sourceforge.net/nrrd/format.html",
             f"type: {_nrrd_type_name(array.dtype)}", f"dimension: {len(sizes)}"]
    for key, value in fields.items():
        lines.append(f"{key}: {value}")
    lines += ["sizes: " + " ".join(str(s) for s in sizes), "endian: little",
              f"encoding: {'gzip' if compress else 'raw'}"]
    for key, value in (key_values or {}).items():
        if "\n" in key or "\n" in str(value) or ":=" in key:
            raise DataError(f"{path}: key {key!r} contains a newline or ':='")
        lines.append(f"{key}:={value}")
    return atomic_write_bytes(path, ("\n".join(lines) + "\n\n").encode("latin-1") + payload)
