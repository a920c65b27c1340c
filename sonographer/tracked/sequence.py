"""Tracked ultrasound sequences: one in-memory type, and PLUS sequence files in and out.

A :class:`TrackedSequence` holds B-mode frames with the pose of every frame's pixel grid in a
reference frame ``Ref`` (SI metres), timestamps, and optionally the probe pose and contact force.
Expert demonstrations, simulated sweeps and real PLUS recordings all use it.

PLUS sequence files (``.igs.mha``, ``.igs.nrrd``, ``.seq.nrrd``) keep frames as a 3-D image
(cols x rows x frames, ``UltrasoundImageOrientation`` MF/MFA: columns towards the marked side, rows
into the depth) and per-frame fields ``Seq_FrameNNNN_<Name>``: ``Timestamp`` (s), ``ImageStatus`` and
transforms ``<From>To<To>Transform`` (16 numbers, row-major, millimetres; the ``Image`` frame in
pixels) with ``...TransformStatus`` (``OK`` or ``INVALID``).  :func:`read_sequence` resolves the chain
to ``ImageToReference`` through the per-frame transforms and fixed calibrations (``ImageToProbe`` from
a device-set XML or given directly), exactly as PLUS does, e.g.
``ImageToReference = inv(ReferenceToTracker) * ProbeToTracker * ImageToProbe``; frames whose
transforms are not OK are skipped and counted in ``metadata``.  :func:`write_sequence` writes
``ImageToReferenceTransform`` (and ``ProbeToReferenceTransform``, ``ContactForce`` when present), so
sonographer's recordings load in PLUS and 3D Slicer, and read back through the same code as real ones.

Units: inside SI metres; in files mm and pixels (converted here, at the edge).
"""

from __future__ import annotations

import json
import os
import re
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sonographer.errors import DataError
from sonographer.geometry import ImageGeometry
from sonographer.reporting import check_output_path
from sonographer.tracked import fileio
from sonographer.tracked.plus_config import PlusDeviceSet, read_plus_config

MM_PER_M = 1000.0
_FRAME_FIELD = re.compile(r"^Seq_Frame(\d+)_(.+)$")


def _mm_to_m(X_mm: np.ndarray, pixel_source: bool) -> np.ndarray:
    """Converts PLUS matrices (..., 4, 4) in mm to metres.

    ``pixel_source``: the source frame is an image in pixels, so every row 0-2 (scale and translation)
    converts; otherwise only the translation does.
    """
    X = np.array(X_mm, dtype=float, copy=True)
    if pixel_source:
        X[..., :3, :] /= MM_PER_M
    else:
        X[..., :3, 3] /= MM_PER_M
    return X


def _m_to_mm(X_m: np.ndarray, pixel_source: bool) -> np.ndarray:
    """Inverse of :func:`_mm_to_m`."""
    X = np.array(X_m, dtype=float, copy=True)
    if pixel_source:
        X[..., :3, :] *= MM_PER_M
    else:
        X[..., :3, 3] *= MM_PER_M
    return X


def _first_bad_frame(values: np.ndarray) -> int | None:
    """Index of the first entry along axis 0 holding a non-finite value, or None."""
    finite = np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)
    bad = np.flatnonzero(~finite)
    return int(bad[0]) if bad.size else None


@dataclass
class TrackedSequence:
    """Tracked B-mode frames with their poses (SI units).

    Attributes:
        frames: uint8 (N, rows, cols); row 0 at the probe face, columns along the probe's long axis.
        X_RefImage: (N, 4, 4): pixel coordinates (col, row, 0, 1) -> reference frame, metres.  Its
            first two columns are the column and row steps (length = pixel spacing).
        timestamps_s: (N,) acquisition times, seconds.
        pixel_spacing_m: (2,) (dx along columns, dz along rows), metres.
        X_RefProbe: optional (N, 4, 4) rigid pose of the probe in Ref, metres.  For sonographer's own
            recordings this is the imaging frame I (``X_RefImage = X_RefProbe @ geometry.X_IImage()``);
            for PLUS recordings it is PLUS's ``Probe`` (tracking marker) frame.
        contact_force_N: optional (N,) contact force along z_I, newtons, positive when pressing.
        metadata: provenance (source file, skipped frames, transform chain, ...).
    """

    frames: np.ndarray
    X_RefImage: np.ndarray
    timestamps_s: np.ndarray
    pixel_spacing_m: np.ndarray
    X_RefProbe: np.ndarray | None = None
    contact_force_N: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.frames = np.asarray(self.frames)
        if self.frames.ndim != 3:
            raise DataError(f"frames must be (N, rows, cols), got shape {self.frames.shape}")
        if self.frames.dtype != np.uint8:
            if not np.issubdtype(self.frames.dtype, np.integer) or (
                    self.frames.size and (self.frames.min() < 0 or self.frames.max() > 255)):
                raise DataError(f"frames must be uint8 grey levels, got {self.frames.dtype}")
            self.frames = self.frames.astype(np.uint8)
        n = self.frames.shape[0]
        self.X_RefImage = np.asarray(self.X_RefImage, dtype=float).reshape(-1, 4, 4) if n else np.zeros((0, 4, 4))
        self.timestamps_s = np.asarray(self.timestamps_s, dtype=float).reshape(-1)
        self.pixel_spacing_m = np.asarray(self.pixel_spacing_m, dtype=float).reshape(2)
        if self.X_RefImage.shape[0] != n:
            raise DataError(f"X_RefImage has {self.X_RefImage.shape[0]} poses for {n} frames")
        if self.timestamps_s.shape[0] != n:
            raise DataError(f"timestamps_s has {self.timestamps_s.shape[0]} entries for {n} frames")
        bad = _first_bad_frame(self.X_RefImage) if n else None
        if bad is not None:
            raise DataError(f"frame {bad}: X_RefImage holds NaN or infinite values")
        bad = _first_bad_frame(self.timestamps_s[:, None]) if n else None
        if bad is not None:
            raise DataError(f"frame {bad}: timestamp is NaN or infinite")
        if not np.all(np.isfinite(self.pixel_spacing_m)) or np.any(self.pixel_spacing_m <= 0):
            raise DataError(f"pixel_spacing_m must be positive, got {self.pixel_spacing_m}")
        if self.X_RefProbe is not None:
            self.X_RefProbe = np.asarray(self.X_RefProbe, dtype=float).reshape(-1, 4, 4)
            if self.X_RefProbe.shape[0] != n:
                raise DataError(f"X_RefProbe has {self.X_RefProbe.shape[0]} poses for {n} frames")
            bad = _first_bad_frame(self.X_RefProbe) if n else None
            if bad is not None:
                raise DataError(f"frame {bad}: X_RefProbe holds NaN or infinite values")
        if self.contact_force_N is not None:
            self.contact_force_N = np.asarray(self.contact_force_N, dtype=float).reshape(-1)
            if self.contact_force_N.shape[0] != n:
                raise DataError(f"contact_force_N has {self.contact_force_N.shape[0]} entries for {n} frames")
            bad = _first_bad_frame(self.contact_force_N[:, None]) if n else None
            if bad is not None:
                raise DataError(f"frame {bad}: contact force is NaN or infinite")

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    @property
    def image_shape(self) -> tuple[int, int]:
        """(rows, cols) of every frame."""
        return int(self.frames.shape[1]), int(self.frames.shape[2])

    @classmethod
    def from_frames(cls, frames: Sequence[np.ndarray], X_RefImage: Sequence[np.ndarray] | np.ndarray,
                    timestamps_s: Sequence[float] | np.ndarray, pixel_spacing_m: Sequence[float],
                    X_RefProbe: Sequence[np.ndarray] | np.ndarray | None = None,
                    contact_force_N: Sequence[float] | np.ndarray | None = None,
                    metadata: dict[str, Any] | None = None) -> "TrackedSequence":
        """Builds a sequence from a list of frames, checking each frame's size (names the first bad frame)."""
        frames = list(frames)
        if frames:
            shape0 = np.shape(frames[0])
            if len(shape0) != 2:
                raise DataError(f"frame 0: expected a 2-D image (rows, cols), got shape {shape0}")
            for index, frame in enumerate(frames):
                if np.shape(frame) != shape0:
                    raise DataError(f"frame {index}: size {np.shape(frame)} differs from frame 0's {shape0}; "
                                    "all frames of a sequence must have the same size")
            stacked = np.stack([np.asarray(f) for f in frames])
        else:
            stacked = np.zeros((0, 0, 0), dtype=np.uint8)
        return cls(frames=stacked, X_RefImage=np.asarray(X_RefImage, dtype=float).reshape(-1, 4, 4),
                   timestamps_s=np.asarray(timestamps_s, dtype=float), pixel_spacing_m=np.asarray(pixel_spacing_m),
                   X_RefProbe=None if X_RefProbe is None else np.asarray(X_RefProbe, dtype=float),
                   contact_force_N=None if contact_force_N is None else np.asarray(contact_force_N, dtype=float),
                   metadata=dict(metadata or {}))

    @classmethod
    def from_probe_poses(cls, frames: np.ndarray | Sequence[np.ndarray], X_RefI: np.ndarray,
                         geometry: ImageGeometry, timestamps_s: np.ndarray | Sequence[float],
                         contact_force_N: np.ndarray | Sequence[float] | None = None,
                         metadata: dict[str, Any] | None = None) -> "TrackedSequence":
        """A sequence from simulated or robot frames and poses ``X_RefI`` (N, 4, 4) of the imaging frame I.

        ``X_RefImage = X_RefI @ geometry.X_IImage()`` (pixel centres as in :mod:`sonographer.geometry`).
        """
        X_RefI = np.asarray(X_RefI, dtype=float).reshape(-1, 4, 4)
        frames = list(frames) if not isinstance(frames, np.ndarray) else list(frames)
        for index, frame in enumerate(frames):
            if np.shape(frame) != (geometry.rows, geometry.cols):
                raise DataError(f"frame {index}: size {np.shape(frame)} differs from the image geometry's "
                                f"({geometry.rows}, {geometry.cols})")
        return cls.from_frames(frames, X_RefI @ geometry.X_IImage(), timestamps_s, (geometry.dx, geometry.dz),
                               X_RefProbe=X_RefI, contact_force_N=contact_force_N, metadata=metadata)

    def subset(self, indices: Sequence[int] | np.ndarray | slice) -> "TrackedSequence":
        """The frames at ``indices`` (same metadata)."""
        idx = np.arange(len(self))[indices]
        return TrackedSequence(
            frames=self.frames[idx], X_RefImage=self.X_RefImage[idx], timestamps_s=self.timestamps_s[idx],
            pixel_spacing_m=self.pixel_spacing_m.copy(),
            X_RefProbe=None if self.X_RefProbe is None else self.X_RefProbe[idx],
            contact_force_N=None if self.contact_force_N is None else self.contact_force_N[idx],
            metadata=dict(self.metadata))


# ----------------------------------------------------------------------------------------------- reading
_ORIENTATION_FLIPS = {"MF": (False, False), "UF": (True, False), "MN": (False, True), "UN": (True, True)}


def _parse_matrix(path: Path, frame: int, name: str, text: str) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        raise DataError(f"{path}: frame {frame}: {name} is not 16 numbers: {text[:60]!r}") from None
    if values.size != 16:
        raise DataError(f"{path}: frame {frame}: {name} has {values.size} numbers, expected 16")
    return values.reshape(4, 4)


def _find_chain(edges: set[tuple[str, str]], source: str, target: str) -> list[tuple[str, str, bool]] | None:
    """Shortest chain of transforms from frame ``source`` to ``target``: [(from, to, inverted), ...]."""
    neighbours: dict[str, list[tuple[str, tuple[str, str, bool]]]] = {}
    for a, b in sorted(edges):
        neighbours.setdefault(a, []).append((b, (a, b, False)))
        neighbours.setdefault(b, []).append((a, (a, b, True)))
    previous: dict[str, tuple[str, tuple[str, str, bool]] | None] = {source: None}
    queue = deque([source])
    while queue:
        node = queue.popleft()
        if node == target:
            chain = []
            while previous[node] is not None:
                parent, edge = previous[node]
                chain.append(edge)
                node = parent
            return chain[::-1]
        for other, edge in neighbours.get(node, []):
            if other not in previous:
                previous[other] = (node, edge)
                queue.append(other)
    return None


def _split_transform_name(name: str) -> tuple[str, str] | None:
    match = re.fullmatch(r"([A-Za-z0-9]+?)To([A-Z][A-Za-z0-9]*)Transform", name)
    return (match.group(1), match.group(2)) if match else None


def read_sequence(path: str | os.PathLike, config: str | os.PathLike | PlusDeviceSet | None = None,
                  image_to_probe_mm: np.ndarray | None = None, image_frame: str = "Image",
                  reference_frame: str | None = None, probe_frame: str = "Probe") -> TrackedSequence:
    """Reads a PLUS sequence file (.igs.mha, .igs.nrrd, .seq.nrrd) into a :class:`TrackedSequence`.

    Args:
        path: the sequence file.
        config: a PLUS device-set XML (path or :class:`PlusDeviceSet`) whose CoordinateDefinitions add
            fixed transforms (e.g. ImageToProbe); its VolumeReconstruction element may name the image
            and reference frames.
        image_to_probe_mm: an ``ImageToProbe`` calibration (4 x 4, mm per pixel) given directly.
        image_frame / reference_frame: frame names of the chain to resolve (reference defaults to the
            config's ReferenceCoordinateFrame, else ``Reference``).
        probe_frame: frame whose pose fills ``X_RefProbe`` when the chain reaches it.

    Frames whose ImageStatus or any transform on the chain is not OK are skipped; ``metadata``
    lists them (``skipped_frames``).  Raises :class:`DataError` naming the file and frame for a
    truncated or corrupt file, a missing or malformed field, or a NaN transform.
    """
    path = Path(path)
    device_set = read_plus_config(config) if isinstance(config, (str, os.PathLike)) else config
    if reference_frame is None:
        reference_frame = (device_set.reconstruction.reference_frame
                           if device_set is not None and device_set.reconstruction is not None else "Reference")
    kind = fileio.file_kind(path)
    if kind == "mha":
        header, array = fileio.read_metaimage(path)
        extra = header
    else:
        fields, key_values, array = fileio.read_nrrd(path)
        header = fields
        extra = key_values
    if array.ndim == 2:
        array = array[None]
    if array.ndim == 4 and array.shape[1] == 1:
        array = array[:, 0]                             # Slicer .seq.nrrd: frames of 1-slice volumes
    if array.ndim != 3:
        raise DataError(f"{path}: expected a 2-D image sequence (cols x rows x frames), got {array.ndim}-D pixel data")
    n_frames = array.shape[0]
    if n_frames == 0:
        raise DataError(f"{path}: the sequence contains no frames")
    orientation = extra.get("UltrasoundImageOrientation", "MF").strip().upper()
    flips = _ORIENTATION_FLIPS.get(orientation[:2])
    if flips is None:
        raise DataError(f"{path}: unsupported UltrasoundImageOrientation {orientation!r} (use MF, MN, UF or UN)")
    if flips[0]:
        array = array[:, :, ::-1]
    if flips[1]:
        array = array[:, ::-1, :]
    per_frame: list[dict[str, str]] = [dict() for _ in range(n_frames)]
    for key, value in extra.items():
        match = _FRAME_FIELD.match(key)
        if match:
            index = int(match.group(1))
            if index >= n_frames:
                raise DataError(f"{path}: field {key} names frame {index} but the file holds {n_frames} frames")
            per_frame[index][match.group(2)] = value.strip()

    # Transform graph: per-frame transforms (names taken from all frames) plus fixed calibrations.
    frame_transforms = sorted({name for fields_k in per_frame for name in fields_k
                               if name.endswith("Transform") and _split_transform_name(name)})
    fixed: dict[tuple[str, str], np.ndarray] = {}
    if device_set is not None:
        fixed.update(device_set.transforms)
    if image_to_probe_mm is not None:
        fixed[(image_frame, probe_frame)] = np.asarray(image_to_probe_mm, dtype=float).reshape(4, 4)
    edges = {_split_transform_name(name) for name in frame_transforms}
    edges = {e for e in edges if e is not None} | set(fixed)

    def resolve(target: str) -> list[tuple[str, str, bool]] | None:
        if image_frame == target:
            return []
        return _find_chain(edges, image_frame, target)

    chain = resolve(reference_frame)
    if chain is None:
        have = ", ".join(f"{a}To{b}" for a, b in sorted(edges)) or "none"
        hint = "" if device_set is not None or image_to_probe_mm is not None else \
            " (give the PLUS device-set config with the ImageToProbe calibration: --config)"
        raise DataError(f"{path}: cannot build {image_frame}To{reference_frame} from the transforms "
                        f"available ({have}){hint}")

    def chain_matrices(chain_: list[tuple[str, str, bool]]) -> tuple[np.ndarray, np.ndarray]:
        """(N, 4, 4) product of the chain in PLUS units, and (N,) bool 'all transforms OK'."""
        total = np.broadcast_to(np.eye(4), (n_frames, 4, 4)).copy()
        ok = np.ones(n_frames, dtype=bool)
        for a, b, inverted in chain_:
            if (a, b) in fixed:
                M = np.broadcast_to(fixed[(a, b)], (n_frames, 4, 4)).copy()
            else:
                name = f"{a}To{b}Transform"
                M = np.empty((n_frames, 4, 4))
                for k in range(n_frames):
                    if name not in per_frame[k]:
                        raise DataError(f"{path}: frame {k} has no {name} field (Seq_Frame{k:04d}_{name})")
                    M[k] = _parse_matrix(path, k, name, per_frame[k][name])
                    status = per_frame[k].get(name + "Status", "OK").upper()
                    if status != "OK":
                        ok[k] = False
                    elif not np.all(np.isfinite(M[k])):
                        raise DataError(f"{path}: frame {k}: {name} holds NaN or infinite values "
                                        "but its status is OK")
                bad = ~ok
                M[bad] = np.eye(4)
            if inverted:
                try:
                    M = np.linalg.inv(M)
                except np.linalg.LinAlgError:
                    raise DataError(f"{path}: a {a}To{b} transform is singular") from None
            # Chain runs image -> ... -> target: X_target_source = M_last @ ... @ M_first.
            total = M @ total
        return total, ok

    M_image, ok = chain_matrices(chain)
    image_ok = np.array([per_frame[k].get("ImageStatus", "OK").upper() == "OK" for k in range(n_frames)])
    valid = ok & image_ok
    timestamps = np.empty(n_frames)
    for k in range(n_frames):
        text = per_frame[k].get("Timestamp")
        if text is None:
            timestamps[k] = np.nan
            if valid[k]:
                raise DataError(f"{path}: frame {k} has no Timestamp field (Seq_Frame{k:04d}_Timestamp)")
            continue
        try:
            timestamps[k] = float(text)
        except ValueError:
            raise DataError(f"{path}: frame {k}: Timestamp {text!r} is not a number") from None
        if valid[k] and not np.isfinite(timestamps[k]):
            raise DataError(f"{path}: frame {k}: Timestamp is NaN or infinite")
    skipped = [int(k) for k in np.flatnonzero(~valid)]
    if not valid.any():
        raise DataError(f"{path}: no frame has a valid {image_frame}To{reference_frame} transform "
                        f"({n_frames} frames skipped)")
    idx = np.flatnonzero(valid)
    X_RefImage = _mm_to_m(M_image[idx], pixel_source=True)

    X_RefProbe = None
    probe_chain = _find_chain(edges, probe_frame, reference_frame) if probe_frame in {e for ed in edges for e in ed} else None
    if probe_chain is not None:
        M_probe, probe_ok = chain_matrices(probe_chain)
        if probe_ok[idx].all():
            X_RefProbe = _mm_to_m(M_probe[idx], pixel_source=False)

    contact = None
    if all("ContactForce" in per_frame[k] for k in idx):
        try:
            contact = np.array([float(per_frame[k]["ContactForce"]) for k in idx])
        except ValueError:
            raise DataError(f"{path}: a ContactForce field is not a number") from None

    spacing_text = extra.get("SonographerPixelSpacingMm")
    if spacing_text is not None:
        try:
            pixel_spacing_m = np.array([float(v) for v in spacing_text.split()]) / MM_PER_M
        except ValueError:
            raise DataError(f"{path}: SonographerPixelSpacingMm {spacing_text!r} is not two numbers") from None
    else:
        pixel_spacing_m = np.median(np.linalg.norm(X_RefImage[:, :3, :2], axis=1), axis=0)
    metadata: dict[str, Any] = {}
    if "SonographerMetadata" in extra:
        try:
            metadata.update(json.loads(extra["SonographerMetadata"]))
        except json.JSONDecodeError:
            raise DataError(f"{path}: SonographerMetadata is not valid JSON") from None
    metadata.update({
        "source": str(path), "frames_in_file": n_frames, "skipped_frames": skipped,
        "skipped_count": len(skipped), "image_orientation": orientation,
        "transform_chain": " * ".join(f"{'inv(' if inv else ''}{a}To{b}{')' if inv else ''}"
                                      for a, b, inv in reversed(chain)),
        "plus_image_frame": image_frame, "plus_reference_frame": reference_frame,
        "frame_indices_in_file": [int(k) for k in idx],
    })
    return TrackedSequence(frames=np.ascontiguousarray(array[idx]), X_RefImage=X_RefImage,
                           timestamps_s=timestamps[idx], pixel_spacing_m=pixel_spacing_m,
                           X_RefProbe=X_RefProbe, contact_force_N=contact, metadata=metadata)


# ----------------------------------------------------------------------------------------------- writing
def _matrix_text(M: np.ndarray) -> str:
    return fileio.format_numbers(M.reshape(16))


def _metadata_json(metadata: dict[str, Any]) -> str:
    keep = {k: v for k, v in metadata.items() if k not in (
        "source", "frames_in_file", "skipped_frames", "skipped_count", "image_orientation",
        "transform_chain", "frame_indices_in_file", "plus_image_frame", "plus_reference_frame")}
    return json.dumps(keep, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o),
                      separators=(",", ":"))


def write_sequence(seq: TrackedSequence, path: str | os.PathLike, compress: bool = True,
                   inputs: Sequence[str | os.PathLike] = ()) -> Path:
    """Writes ``seq`` as a PLUS sequence file (.igs.mha, .igs.nrrd or .seq.nrrd by extension), atomically.

    Per frame: ``ImageToReferenceTransform`` (mm per pixel), ``ProbeToReferenceTransform`` (mm) when
    ``X_RefProbe`` is set, ``ContactForce`` (N) when set, ``Timestamp`` (s), ``ImageStatus``.  The
    header keeps the pixel spacing and JSON metadata so the file reads back identically.  ``inputs``
    are paths the output must not overwrite.
    """
    path = check_output_path(path, inputs)
    if len(seq) == 0:
        raise DataError(f"{path}: cannot write an empty sequence (no frames)")
    kind = fileio.file_kind(path)
    M_image = _m_to_mm(seq.X_RefImage, pixel_source=True)
    M_probe = None if seq.X_RefProbe is None else _m_to_mm(seq.X_RefProbe, pixel_source=False)
    common = {
        "UltrasoundImageOrientation": "MFA",
        "UltrasoundImageType": "BRIGHTNESS",
        "SonographerPixelSpacingMm": fileio.format_numbers(seq.pixel_spacing_m * MM_PER_M),
        "SonographerMetadata": _metadata_json(seq.metadata),
    }
    frame_fields: dict[str, str] = {}
    for k in range(len(seq)):
        prefix = f"Seq_Frame{k:04d}_"
        frame_fields[prefix + "ImageToReferenceTransform"] = _matrix_text(M_image[k])
        frame_fields[prefix + "ImageToReferenceTransformStatus"] = "OK"
        if M_probe is not None:
            frame_fields[prefix + "ProbeToReferenceTransform"] = _matrix_text(M_probe[k])
            frame_fields[prefix + "ProbeToReferenceTransformStatus"] = "OK"
        if seq.contact_force_N is not None:
            frame_fields[prefix + "ContactForce"] = fileio.format_number(seq.contact_force_N[k])
        frame_fields[prefix + "Timestamp"] = fileio.format_number(seq.timestamps_s[k])
        frame_fields[prefix + "ImageStatus"] = "OK"
    if kind == "mha":
        return fileio.write_metaimage(path, seq.frames, spacing=(1, 1, 1), offset=(0, 0, 0),
                                      fields={**common, **frame_fields}, compress=compress,
                                      kinds="domain domain list")
    if path.name.lower().endswith(".seq.nrrd"):
        # 3D Slicer's volume-sequence layout: 3-D frames (cols x rows x 1) along a list axis of time.
        fields = {"space": "left-posterior-superior", "space directions": "(1,0,0) (0,1,0) (0,0,1) none",
                  "kinds": "domain domain domain list", "space origin": "(0,0,0)"}
        slicer = {"axis 3 index type": "numeric", "axis 3 quantity": "time", "axis 3 unit": "s",
                  "axis 3 index values": " ".join(fileio.format_number(t) for t in seq.timestamps_s)}
        return fileio.write_nrrd(path, seq.frames[:, None], fields=fields,
                                 key_values={**slicer, **common, **frame_fields}, compress=compress)
    # PLUS's own NRRD sequence layout (vtkIGSIONrrdSequenceIO): 2-D space, frames along a list axis.
    fields = {"space dimension": "2", "space directions": "(1,0) (0,1) none",
              "kinds": "domain domain list", "space origin": "(0,0)"}
    return fileio.write_nrrd(path, seq.frames, fields=fields, key_values={**common, **frame_fields},
                             compress=compress)


__all__ = ["TrackedSequence", "read_sequence", "write_sequence"]
