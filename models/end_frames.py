"""Where a low last-frame reward comes from: the expert's final pose, or the images the recording made.

For every demonstration of a folder written by ``sonographer demos record`` (its ``demos.json`` holds the
recording's settings) the expert's plan is made again from the same seed (plans are deterministic) and
these images are scored with one reward scorer, per demonstration:

- ``station_last``: the recorded last frame (in a station recording: the robot's pose and contact);
- ``kinematic_end``: the B-mode simulator's image at the plan's final pose, without the robot (lowered to
  contact as kinematic recordings are);
- ``kinematic_standard``: the simulator's image at the phantom's standard pose;
- ``at_recorded``: the simulator's image at the recorded last pose and force (for a kinematic recording the
  recorded frame itself; for a station recording, the station's pose rendered without the station);
- ``along_beam``: the simulator's images at the recorded last pose moved along its beam axis z_I by each
  offset (positive: pressed deeper);
- ``tissue_fraction`` (with a tissue): the share of the image's pixels showing that tissue at the recorded
  last pose, from the phantom's labels;
- ``other_speckle`` (with speckle seeds): the image at the recorded last pose from simulators with seeds
  1..N (other scatterer realizations of the same anatomy): how much of the score is speckle;
- ``plan_vs_standard_mm`` / ``_deg``: the plan's final pose against the standard pose (offset in the standard
  image frame, mm; angle, deg): the expert's final scatter;
- ``station_vs_plan_mm`` / ``_deg`` (station recordings, whose poses are in W): the recorded last pose
  against the planned one, offset in the planned image frame I (x along the probe, z along the beam).

Once per folder, with across-plane offsets: ``standard_across_plane``, the standard pose moved out of its
plane along y_I by each offset, scored calibrated and raw (and its tissue fraction): how sharply the reward
falls either side of the standard plane.

If ``kinematic_end`` is high and ``station_last`` low, the shortfall comes from how the station's images
differ from the simulator's at the same planned pose; if ``kinematic_end`` is already low, from the expert's
final scatter.  ``at_recorded`` tells the two station causes apart.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from sonographer.errors import DataError, SonographerError

#: Largest offset (mm) of the pose moves; farther moves leave the phantom's field of interest.
MAX_OFFSET_MM = 20.0


@dataclass
class EndFrameConfig:
    """What to score beyond the recorded last frame, the re-planned end pose and the standard pose.

    Attributes:
        along_beam_mm: offsets (mm) of the recorded last pose along its beam axis z_I (positive: deeper).
        across_plane_mm: offsets (mm) of the standard pose along y_I, out of its plane (empty: none).
        speckle_seeds: number N of other scatterer realizations (seeds 1..N) at the recorded last pose.
        tissue: a tissue name of the phantom (e.g. ``sinus``) whose share of each image is reported, or None.
    """

    along_beam_mm: Sequence[float] = (-0.5, 0.5, 1.0)
    across_plane_mm: Sequence[float] = ()
    speckle_seeds: int = 0
    tissue: str | None = None

    def __post_init__(self) -> None:
        for name in ("along_beam_mm", "across_plane_mm"):
            offsets = [float(v) for v in getattr(self, name)]
            if not all(np.isfinite(offsets)) or max((abs(v) for v in offsets), default=0.0) > MAX_OFFSET_MM:
                raise SonographerError(f"{name.replace('_', '-')}: offsets must be finite and within "
                                       f"+-{MAX_OFFSET_MM:g} mm, got {offsets}")
            setattr(self, name, offsets)
        if self.speckle_seeds < 0:
            raise SonographerError(f"speckle seeds must be >= 0, got {self.speckle_seeds}")


def pose_offset(X_PhI_planned: np.ndarray, X_WPh: np.ndarray, X_WI_recorded: np.ndarray) -> tuple[list[float], float]:
    """The recorded pose relative to the planned one: the offset (mm, in the planned image frame I) and the
    angle between them (deg).  ``X_PhI_planned``: planned image pose in Ph; ``X_WPh``: phantom in W;
    ``X_WI_recorded``: recorded image pose in W (all (4, 4), metres)."""
    X_IplanIrec = np.linalg.inv(X_PhI_planned) @ np.linalg.inv(X_WPh) @ X_WI_recorded
    cos = (np.trace(X_IplanIrec[:3, :3]) - 1.0) / 2.0
    return (X_IplanIrec[:3, 3] * 1e3).tolist(), float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def moved_along_axis(X_PhI: np.ndarray, axis: int, offset_m: float) -> np.ndarray:
    """``X_PhI`` (4, 4) translated by ``offset_m`` (m) along its own axis ``axis`` (0 x_I, 1 y_I, 2 z_I); a copy."""
    X = np.array(X_PhI, dtype=float, copy=True)
    X[:3, 3] += X[:3, axis] * float(offset_m)
    return X


def moved_along_beam(X_PhI: np.ndarray, offset_m: float) -> np.ndarray:
    """``X_PhI`` (4, 4) translated by ``offset_m`` (m) along its own beam axis z_I (positive: deeper)."""
    return moved_along_axis(X_PhI, 2, offset_m)


def read_recording_config(folder: str | Path):
    """The :class:`~sonographer.demos.recording.RecordConfig` of a folder written by ``sonographer demos
    record``; DataError when its ``demos.json`` is missing or of another kind."""
    from sonographer.demos.recording import RecordConfig

    listing = Path(folder) / "demos.json"
    if not listing.is_file():
        raise DataError(f"{listing} not found: the demonstrations must be a folder written by sonographer demos record")
    try:
        return RecordConfig.from_listing(json.loads(listing.read_text())["config"])
    except (KeyError, TypeError, ValueError) as error:
        raise DataError(f"{listing} is not a recording listing of sonographer demos record ({error!r})") from None


def end_frame_scores(scorer, folder: str | Path, config: EndFrameConfig) -> dict:
    """The figures listed in the module docstring for every demonstration of ``folder``.

    Args:
        scorer: a :class:`~sonographer.models.scoring.RewardScorer` (its calibrated score is reported; the
            across-plane section also holds the raw one).
        folder: a folder written by ``sonographer demos record``.
        config: what to score beyond the three base images.

    Returns:
        ``{"demonstrations": [row per demonstration], "tissue": name or None, "standard_across_plane":
        {...} or None}``.

    Raises:
        SonographerError: a missing demonstration, an unknown tissue, an unreadable listing.
    """
    from sonographer.demos.recording import lowered_to_contact, plan_recorded_demonstration, preset_name_for
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.scoring import apply_calibration

    recording = read_recording_config(folder)
    demos = {d.name: d for d in load_demonstrations([folder])}
    phantom = get_phantom(recording.phantom)
    preset = get_preset(preset_name_for(recording, phantom), recording.gain_db)
    geometry = preset.geometry(recording.rows, recording.cols)
    simulator = BModeSimulator(phantom, preset, geometry=geometry, seed=0)
    other_speckle = [BModeSimulator(phantom, preset, geometry=geometry, seed=seed)
                     for seed in range(1, config.speckle_seeds + 1)]
    tissue = None if config.tissue is None else phantom.tissue_index(config.tissue)
    force_N = float(recording.expert.contact_force_N)

    def tissue_fraction(X_PhI: np.ndarray) -> float:
        return float(np.mean(simulator.tissue_labels(X_PhI) == tissue))

    X_PhI_standard = lowered_to_contact(phantom.target_pose_Ph(), recording.press_depth_m)
    standard = simulator.image(X_PhI_standard, force_N)
    across_plane = None
    if config.across_plane_mm:
        moved = [moved_along_axis(X_PhI_standard, 1, mm * 1e-3) for mm in config.across_plane_mm]
        raw = scorer.raw_score(np.stack([simulator.image(X, force_N) for X in moved]))
        calibrated = raw if scorer.calibration is None else apply_calibration(raw, scorer.calibration)
        across_plane = {"offsets_mm": list(config.across_plane_mm), "rewards": [float(v) for v in calibrated],
                        "raw_rewards": [float(v) for v in raw]}
        if tissue is not None:
            across_plane["tissue_fraction"] = [tissue_fraction(X) for X in moved]
    X_WPh = None
    if recording.mode == "station":  # Drake only here: a kinematic recording's poses are in Ph already
        from sonographer.demos.station_recording import station_scenario
        from sonographer.diagrams.station import phantom_pose_in_world

        X_WPh = phantom_pose_in_world(station_scenario(recording))
    rows = []
    for k in range(recording.count):
        name = f"{phantom.name}_{k:02d}"
        if name not in demos:
            raise DataError(f"{folder} lists {recording.count} demonstrations but {name} is missing")
        demo = demos[name]
        plan = plan_recorded_demonstration(recording, phantom, k)
        X_PhI_end = lowered_to_contact(plan.X_PhI[-1], recording.press_depth_m)
        end = simulator.image(X_PhI_end, float(plan.contact_force_N[-1]))
        r = scorer.score(np.stack([demo.frames[-1], end, standard]))
        row = {"name": name, "station_last": float(r[0]), "kinematic_end": float(r[1]),
               "kinematic_standard": float(r[2])}
        row["plan_vs_standard_mm"], row["plan_vs_standard_deg"] = pose_offset(X_PhI_standard, np.eye(4), X_PhI_end)
        X_PhI_recorded = demo.X_RefI[-1]
        if X_WPh is not None:
            row["station_vs_plan_mm"], row["station_vs_plan_deg"] = pose_offset(X_PhI_end, X_WPh, X_PhI_recorded)
            X_PhI_recorded = np.linalg.inv(X_WPh) @ X_PhI_recorded
        forces = demo.contact_force_N
        force = float(forces[-1] if forces is not None else plan.contact_force_N[-1])
        offsets_mm = [0.0, *config.along_beam_mm]
        r = scorer.score(np.stack([simulator.image(moved_along_beam(X_PhI_recorded, mm * 1e-3), force)
                                   for mm in offsets_mm]))
        row["at_recorded"] = float(r[0])
        if tissue is not None:
            row["tissue_fraction"] = tissue_fraction(X_PhI_recorded)
        row["along_beam"] = {"offsets_mm": list(config.along_beam_mm), "rewards": [float(v) for v in r[1:]]}
        if other_speckle:
            r = scorer.score(np.stack([sim.image(X_PhI_recorded, force) for sim in other_speckle]))
            row["other_speckle"] = {"seeds": list(range(1, config.speckle_seeds + 1)),
                                    "rewards": [float(v) for v in r], "mean": float(r.mean()),
                                    "std": float(r.std(ddof=1)) if r.size > 1 else 0.0}
        rows.append(row)
    return {"demonstrations": rows, "tissue": config.tissue, "standard_across_plane": across_plane}
