"""Recording expert demonstrations as PLUS sequence files (``sonographer demos record``).

Two modes:

- ``"station"``: the scripted expert's trajectory drives the acquisition station (``diagrams/station.py``:
  iiwa 7, hybrid force/impedance controller, live ``UsImageSynthesizer``); every 20 ms (50 Hz) the
  recorder keeps the B-mode image, the measured probe pose ``X_WI``, the time and the measured contact
  force.  Poses are in W.
- ``"kinematic"``: the interim mode without the robot (kept for speed and for tests): the B-mode simulator renders the image
  at each commanded pose (the probe lowered so that its whole face touches the surface, plus
  ``press_depth_m``), the contact force is the commanded one.  Poses are in the phantom frame Ph.

Each demonstration is one ``<phantom>_<index>.igs.mha`` file written with the tracked-data module's
:func:`~sonographer.tracked.sequence.write_sequence`, with metadata: phantom, preset, gain, mode, seed,
index, ``off_target`` and the expert's final offset to the target; ``demos.json`` in the folder lists them.

A recording is written into a hidden sibling folder and swapped in only when complete (an atomic exchange
of the two folders where the system offers one, otherwise two renames with interrupts held back), so that
an interrupt at any point leaves either the earlier recording or the new one in ``out_dir``, never a mix.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import tempfile
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from sonographer.demos.expert import ExpertConfig, ExpertPlan, plan_demonstration
from sonographer.errors import SonographerError
from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M

MODES = ("kinematic", "station")
LISTING = "demos.json"
MAX_SEED = 2**32 - 1
RECORDING_SUFFIXES = (".igs.mha", ".igs.nrrd", ".seq.nrrd", ".seq.mha", ".mha", ".nrrd")
"""File endings of a recording's sequence files (what the demonstration loader reads from a folder)."""


@dataclass
class RecordConfig:
    """What ``sonographer demos record`` records.

    Attributes:
        phantom: built-in phantom name.
        count: number of demonstrations; seed: base seed (demonstration k uses seed (seed, k)).
        off_target: indices of demonstrations told to end off target.
        preset: B-mode preset ("" picks "vascular" for vessels, "exvivo" for organs); gain_db: override.
        rows, cols: image size in pixels.
        mode: "kinematic" or "station".
        press_depth_m: kinematic mode: how far the face is pressed below the surface, metres.
        scenario: station mode: built-in scenario name or YAML path (its phantom is replaced by ``phantom``).
        expert: the scripted expert's settings.
    """

    phantom: str
    count: int = 10
    seed: int = 0
    off_target: tuple[int, ...] = ()
    preset: str = ""
    gain_db: float | None = None
    rows: int = 128
    cols: int = 128
    mode: str = "station"
    press_depth_m: float = 0.001
    scenario: str = "default"
    expert: ExpertConfig = field(default_factory=ExpertConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SonographerError(f"unknown recording mode {self.mode!r}; choose one of {', '.join(MODES)}")
        if self.count <= 0:
            raise SonographerError(f"--count must be positive, got {self.count}")
        if not 0 <= int(self.seed) <= MAX_SEED:
            raise SonographerError(f"--seed must be in [0, {MAX_SEED}], got {self.seed}")
        if self.gain_db is not None and not math.isfinite(float(self.gain_db)):
            raise SonographerError(f"--gain-db must be a finite number of dB, got {self.gain_db}")
        if int(self.rows) < 2 or int(self.cols) < 2:
            raise SonographerError(f"--rows and --cols must be at least 2, got {self.rows} x {self.cols}")
        bad = [k for k in self.off_target if not 0 <= int(k) < self.count]
        if bad:
            raise SonographerError(f"--off-target {bad[0]} is not a demonstration index (0 .. {self.count - 1})")
        if not (math.isfinite(self.press_depth_m) and 0.0 <= self.press_depth_m < 0.05):
            raise SonographerError(f"press depth must be in [0, 0.05) m, got {self.press_depth_m}")

    @classmethod
    def from_listing(cls, config: dict) -> "RecordConfig":
        """The config stored as ``demos.json``'s ``"config"`` by :func:`record_demonstrations` (JSON lists back to
        tuples).  Raises KeyError / TypeError on a dict of another shape."""
        expert = ExpertConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config["expert"].items()})
        return cls(**{**config, "off_target": tuple(config["off_target"]), "expert": expert})


def plan_recorded_demonstration(config: RecordConfig, phantom, index: int) -> ExpertPlan:
    """The expert's plan of demonstration ``index`` of the recording ``config`` on ``phantom`` (deterministic:
    the same plan whenever the recording is made or re-planned)."""
    return plan_demonstration(phantom.target_pose_Ph(), phantom.target_kind, demo_seed(config.seed, index),
                              config.expert, off_target=index in config.off_target,
                              pivot_depth_m=phantom.target_depth_m())


def demo_seed(seed: int, index: int) -> int:
    """The seed of demonstration ``index`` of a recording with base seed ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def lowered_to_contact(X_PhI: np.ndarray, press_depth_m: float) -> np.ndarray:
    """``X_PhI`` moved down along z_Ph so that the highest face corner is ``press_depth_m`` below the surface."""
    corners_I = np.array([[sx * PROBE_WIDTH_M / 2, sy * PROBE_THICKNESS_M / 2, 0.0]
                          for sx in (-1, 1) for sy in (-1, 1)])
    z = corners_I @ X_PhI[:3, :3].T[:, 2] + X_PhI[2, 3]
    X = X_PhI.copy()
    X[2, 3] -= float(z.max()) + press_depth_m
    return X


def preset_name_for(config: RecordConfig, phantom) -> str:
    """The B-mode preset a recording uses: ``config.preset``, or the phantom kind's default."""
    from sonographer.imaging.presets import default_preset_name

    return config.preset or default_preset_name(phantom.kind)


def record_kinematic(config: RecordConfig, plan: ExpertPlan, simulator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Images (N, rows, cols), poses X_PhI (N, 4, 4) and forces (N,) along a plan, without the robot."""
    poses = np.stack([lowered_to_contact(X, config.press_depth_m) for X in plan.X_PhI])
    frames = np.stack([simulator.image(X, float(f)) for X, f in zip(poses, plan.contact_force_N)])
    return frames, poses, plan.contact_force_N.copy()


def recording_bytes(config: RecordConfig, phantom) -> float:
    """Estimated peak memory of recording ``config`` on ``phantom``, bytes: the longest demonstration's
    uint8 frames three times over (the frames, the sequence made from them, the file's bytes) plus the
    simulator's floating-point work arrays of one image (about 64 float64 values per pixel)."""
    frames = max(len(plan_recorded_demonstration(config, phantom, k).X_PhI) for k in range(config.count))
    pixels = float(config.rows) * float(config.cols)
    return 3.0 * frames * pixels + 64 * 8 * pixels


def recording_files(folder: Path) -> list[str]:
    """Names of the files of a recording in ``folder``: sequence files (sorted), then ``demos.json``."""
    names = sorted(p.name for p in folder.iterdir() if p.is_file() and p.name.endswith(RECORDING_SUFFIXES))
    return names + ([LISTING] if (folder / LISTING).is_file() else [])


def check_record_folder(out_dir: Path, overwrite: bool) -> None:
    """Refuses ``out_dir`` before anything is recorded (SonographerError): a file; an earlier recording
    without ``overwrite``; files that are not a recording's (``--overwrite`` replaces the whole folder,
    so they would be lost); a parent that cannot be made or written."""
    from sonographer.reporting import check_writable_location

    if out_dir.exists() and not out_dir.is_dir():
        raise SonographerError(f"--out {out_dir} is a file; give a folder")
    check_writable_location(out_dir, "--out")
    if not out_dir.is_dir():
        return
    existing = recording_files(out_dir)
    others = sorted(p.name for p in out_dir.iterdir() if p.name not in existing)
    if existing and not overwrite:
        shown = ", ".join(existing[:3]) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
        raise SonographerError(f"--out {out_dir} already holds {shown} from an earlier recording; choose another "
                               "--out, or pass --overwrite to replace them")
    if others:
        shown = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        raise SonographerError(f"--out {out_dir} holds {shown}, which are not a recording's files; a recording "
                               "replaces the whole folder: move them out or choose another --out")


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """Holds SIGINT back inside the block and raises KeyboardInterrupt after it if one came (main thread
    only; elsewhere Python delivers no KeyboardInterrupt, so nothing needs holding)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def exchange_folders(a: Path, b: Path) -> bool:
    """Atomically swaps the folders ``a`` and ``b`` (Linux ``renameat2`` with ``RENAME_EXCHANGE``); returns
    False where the system offers no such call (nothing is changed then)."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    errno = ctypes.get_errno()
    if errno in (38, 22, 95):  # ENOSYS, EINVAL, EOPNOTSUPP: the call or the flag is not supported here
        return False
    raise OSError(errno, os.strerror(errno), str(a))


def install_recording(staging: Path, out_dir: Path) -> None:
    """Puts the complete recording in ``staging`` at ``out_dir`` (a sibling folder), replacing an existing
    ``out_dir`` so that it holds the old content or the new one at every moment; the old content is then
    deleted.  ``staging`` is gone (or holds the old content, being deleted) afterwards."""
    if not out_dir.exists():
        os.rename(staging, out_dir)
        return
    with contextlib.suppress(OSError):
        os.chmod(staging, os.stat(out_dir).st_mode & 0o7777)  # keep the folder's permissions
    if exchange_folders(staging, out_dir):
        shutil.rmtree(staging, ignore_errors=True)  # now the old content
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
    try:
        with interrupts_held():
            os.replace(out_dir, old / "content")
            try:
                os.rename(staging, out_dir)
            except BaseException:
                os.replace(old / "content", out_dir)
                raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


def record_demonstrations(config: RecordConfig, out_dir: str | Path, show_progress: bool = True,
                          station_recorder: Callable | None = None, overwrite: bool = False) -> list[Path]:
    """Records ``config.count`` demonstrations into ``out_dir``; returns the written files.

    ``station_recorder(config, plan, index) -> (frames, X_WI, forces, timestamps)`` records one plan in
    the station (default: :func:`sonographer.demos.station_recording.record_in_station`).  ``out_dir``
    must be new or empty; one that holds an earlier recording (sequence files, ``demos.json``) is refused
    before anything is recorded unless ``overwrite``, which replaces the whole folder (refused when it holds
    other files).  The recording is made in a hidden sibling folder and swapped in when complete
    (:func:`install_recording`).
    """
    from tqdm import tqdm

    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.reporting import write_json_report
    from sonographer.tracked.sequence import TrackedSequence, write_sequence

    out_dir = Path(out_dir)
    check_record_folder(out_dir, overwrite)
    phantom = get_phantom(config.phantom)
    names = [f"{phantom.name}_{k:02d}.igs.mha" for k in range(config.count)]
    preset = get_preset(preset_name_for(config, phantom), config.gain_db)
    geometry = preset.geometry(config.rows, config.cols)
    simulator = BModeSimulator(phantom, preset, geometry=geometry, seed=0) if config.mode == "kinematic" else None
    if config.mode == "station" and station_recorder is None:
        from sonographer.demos.station_recording import record_in_station

        station_recorder = record_in_station
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.recording-", dir=out_dir.parent))
    except OSError as error:
        raise SonographerError(f"--out {out_dir}: cannot make a folder beside it ({error.strerror})") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700; a recording folder gets mkdir's mode
        listing = []
        for k in tqdm(range(config.count), desc=f"record {config.phantom}", disable=not show_progress, unit="demo"):
            seed = demo_seed(config.seed, k)
            plan = plan_recorded_demonstration(config, phantom, k)
            if config.mode == "kinematic":
                frames, poses, forces = record_kinematic(config, plan, simulator)
                timestamps = plan.timestamps_s
                reference = "Ph"
            else:
                frames, poses, forces, timestamps = station_recorder(config, plan, k)
                reference = "W"
            metadata = {"phantom": phantom.name, "anatomy": phantom.kind, "preset": preset.name,
                        "gain_db": preset.gain_db, "mode": config.mode, "seed": config.seed, "demo_seed": seed,
                        "index": k, "off_target": bool(plan.off_target), "reference_frame": reference,
                        "final_offset_to_target": dict(zip(("dx_m", "dy_m", "rx_rad", "ry_rad", "rz_rad"),
                                                           plan.waypoints[-1].tolist()))}
            seq = TrackedSequence.from_probe_poses(frames, poses, geometry, timestamps, forces, metadata=metadata)
            write_sequence(seq, staging / names[k])
            listing.append({"file": names[k], "frames": len(seq), "off_target": bool(plan.off_target),
                            "duration_s": float(timestamps[-1] - timestamps[0])})
        write_json_report(staging / LISTING, {"config": {**asdict(config), "expert": asdict(config.expert)},
                                              "demonstrations": listing})
        try:
            install_recording(staging, out_dir)
        except OSError as error:
            raise SonographerError(f"cannot put the recording at --out {out_dir}: {error.strerror or error}") from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return [out_dir / name for name in names]
