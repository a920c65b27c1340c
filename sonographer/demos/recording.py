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
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from sonographer.demos.expert import ExpertConfig, ExpertPlan, plan_demonstration
from sonographer.errors import SonographerError
from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M

MODES = ("kinematic", "station")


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


def record_demonstrations(config: RecordConfig, out_dir: str | Path, show_progress: bool = True,
                          station_recorder: Callable | None = None, overwrite: bool = False) -> list[Path]:
    """Records ``config.count`` demonstrations into ``out_dir``; returns the written files.

    ``station_recorder(config, plan, index) -> (frames, X_WI, forces, timestamps)`` records one plan in
    the station (default: :func:`sonographer.demos.station_recording.record_in_station`).  Files of an
    earlier recording that this one would write (``<phantom>_<k>.igs.mha``, ``demos.json``) are refused
    before anything is recorded unless ``overwrite``.
    """
    from tqdm import tqdm

    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.tracked.sequence import TrackedSequence, write_sequence

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise SonographerError(f"--out {out_dir} is a file; give a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    phantom = get_phantom(config.phantom)
    targets = [out_dir / f"{phantom.name}_{k:02d}.igs.mha" for k in range(config.count)] + [out_dir / "demos.json"]
    existing = [p.name for p in targets if p.exists()]
    if existing and not overwrite:
        shown = ", ".join(existing[:3]) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
        raise SonographerError(f"--out {out_dir} already holds {shown} from an earlier recording; choose another "
                               "--out, or pass --overwrite to replace them")
    preset = get_preset(preset_name_for(config, phantom), config.gain_db)
    geometry = preset.geometry(config.rows, config.cols)
    simulator = BModeSimulator(phantom, preset, geometry=geometry, seed=0) if config.mode == "kinematic" else None
    if config.mode == "station" and station_recorder is None:
        from sonographer.demos.station_recording import record_in_station

        station_recorder = record_in_station
    written: list[Path] = []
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
        path = targets[k]
        write_sequence(seq, path)
        written.append(path)
        listing.append({"file": path.name, "frames": len(seq), "off_target": bool(plan.off_target),
                        "duration_s": float(timestamps[-1] - timestamps[0])})
    from sonographer.reporting import write_json_report

    write_json_report(out_dir / "demos.json", {"config": {**asdict(config), "expert": asdict(config.expert)},
                                               "demonstrations": listing})
    return written


