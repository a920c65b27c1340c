"""Where does a low last-frame reward come from: the expert's final pose, or the station's images?

For every demonstration of a folder recorded by ``sonographer demos record`` (its ``demos.json`` holds the
recording's settings), the expert's plan is made again from the same seed (plans are deterministic), and
these images are scored with a reward checkpoint:

- ``station_last``: the recorded last frame (in the station: the robot's pose and contact);
- ``kinematic_end``: the B-mode simulator's image at the plan's final pose, without the robot
  (``lowered_to_contact`` as ``--kinematic`` recordings);
- ``kinematic_standard``: the simulator's image at the phantom's standard pose;
- ``at_recorded``: the simulator's image at the recorded last pose and force (for a kinematic
  recording this is the recorded frame itself; for a station recording, the station's pose without the
  station);
- ``along_beam``: the simulator's images at the recorded last pose moved along its beam axis z_I by each of
  ``--along-beam-mm`` (positive: pressed deeper), scored (``offsets_mm``, ``rewards``);
- ``standard_across_plane`` (with ``--across-plane-mm``, once per folder): the standard pose moved out of
  its plane along y_I by each offset, scored calibrated and raw (how sharply the reward falls off
  either side of the standard plane);
- ``tissue_fraction`` (with ``--tissue NAME``): the fraction of the image's pixels that show tissue NAME
  (e.g. the kidney's ``sinus``) in the centre of the beam at the recorded last pose, from the phantom's
  labels (``BModeSimulator.tissue_labels``); with ``--across-plane-mm`` also per offset.  Whether the last
  frames that score low are the ones that miss a structure;
- ``other_speckle`` (with ``--speckle-seeds N``): the image at the recorded last pose from simulators with
  seeds 1..N, i.e. the same pose and anatomy with other scatterer realizations (``seeds``, ``rewards``,
  their ``mean`` and ``std``): how much of the score is speckle.

If ``kinematic_end`` is high and ``station_last`` low, the shortfall comes from how the station's images
differ from the simulator's at the same planned pose; if ``kinematic_end`` is already low, from the
expert's final scatter.  ``at_recorded`` tells the two station causes apart: if it scores as
``station_last``, the robot's small offset from the plan is what moved the score; if it scores as
``kinematic_end``, the station's image differs from the simulator's at the very same pose.  ``along_beam``
shows how much the score depends on how deep the probe sits.  For station recordings (poses in W) the
recorded last pose is also compared with the planned one (``station_vs_plan_mm``: the offset in the
planned image frame I, x along the probe, z along the beam; ``station_vs_plan_deg``: the angle between
them), i.e. how far the robot ended from the plan.  ``plan_vs_standard_mm`` / ``_deg`` compare the plan's
final pose with the standard pose the same way (offset in the standard image frame; angle): the expert's
final scatter.  Usage::

    python scripts/reward_end_frames.py --model models/checkpoints/mi_gpsr_kidney_multi.pt \
        --demos runs/demos_station/kidney_unseen [--along-beam-mm -0.5 0.5 1] [--across-plane-mm -1 1]
        [--speckle-seeds 5] [--tissue sinus] [--report PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def pose_offset(X_PhI_planned: np.ndarray, X_WPh: np.ndarray, X_WI_recorded: np.ndarray) -> tuple[list[float], float]:
    """The recorded pose relative to the planned one: the offset (mm, in the planned image frame I) and the
    angle between them (deg).  ``X_PhI_planned``: planned image pose in Ph; ``X_WPh``: phantom in W;
    ``X_WI_recorded``: recorded image pose in W (all (4, 4), metres)."""
    X_IplanIrec = np.linalg.inv(X_PhI_planned) @ np.linalg.inv(X_WPh) @ X_WI_recorded
    cos = (np.trace(X_IplanIrec[:3, :3]) - 1.0) / 2.0
    return (X_IplanIrec[:3, 3] * 1e3).tolist(), float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def offset_text(offset_mm: list[float], angle_deg: float) -> str:
    """``+x.xx, +y.yy, +z.zz; a.aa``: a pose offset (mm) and angle (deg) as the table prints them."""
    return ", ".join(f"{v:+.2f}" for v in offset_mm) + f"; {angle_deg:.2f}"


def moved_along_axis(X_PhI: np.ndarray, axis: int, offset_m: float) -> np.ndarray:
    """``X_PhI`` (4, 4) translated by ``offset_m`` along its own axis ``axis`` (0 x_I, 1 y_I, 2 z_I)."""
    X = np.array(X_PhI, dtype=float, copy=True)
    X[:3, 3] += X[:3, axis] * float(offset_m)
    return X


def moved_along_beam(X_PhI: np.ndarray, offset_m: float) -> np.ndarray:
    """``X_PhI`` (4, 4) translated by ``offset_m`` along its own beam axis z_I (positive: deeper)."""
    return moved_along_axis(X_PhI, 2, offset_m)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, help="reward checkpoint")
    parser.add_argument("--demos", required=True, help="a folder written by sonographer demos record")
    parser.add_argument("--along-beam-mm", type=float, nargs="+", default=[-0.5, 0.5, 1.0],
                        metavar="MM", help="offsets along the beam of the recorded last pose to score, mm "
                        "(positive: deeper; default -0.5 0.5 1)")
    parser.add_argument("--across-plane-mm", type=float, nargs="+", default=[], metavar="MM",
                        help="also score the standard pose moved out of its plane (along y_I) by each offset, mm "
                        "(raw and calibrated; default none)")
    parser.add_argument("--speckle-seeds", type=int, default=0, metavar="N",
                        help="also score the recorded last pose with N other scatterer realizations (default 0)")
    parser.add_argument("--tissue", metavar="NAME", help="also report the fraction of each last frame showing this "
                        "tissue of the phantom (e.g. sinus; default none)")
    parser.add_argument("--report", help="JSON report path")
    args = parser.parse_args(argv)
    for flag, offsets in (("--along-beam-mm", args.along_beam_mm), ("--across-plane-mm", args.across_plane_mm)):
        if not all(np.isfinite(offsets)) or max((abs(v) for v in offsets), default=0.0) > 20.0:
            parser.error(f"{flag}: offsets must be finite and within +-20 mm")
    if args.speckle_seeds < 0:
        parser.error(f"--speckle-seeds must be >= 0, got {args.speckle_seeds}")

    import torch

    torch.set_num_threads(1)
    from sonographer.demos.recording import (RecordConfig, lowered_to_contact, plan_recorded_demonstration,
                                             preset_name_for)
    from sonographer.errors import SonographerError
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.scoring import RewardScorer, apply_calibration
    from sonographer.reporting import write_json_report

    try:
        listing = Path(args.demos) / "demos.json"
        if not listing.is_file():
            raise SonographerError(f"{listing} not found: --demos must be a folder written by sonographer demos record")
        config = RecordConfig.from_listing(json.loads(listing.read_text())["config"])
        scorer = RewardScorer.from_checkpoint(args.model)
        demos = {d.name: d for d in load_demonstrations([args.demos])}
        phantom = get_phantom(config.phantom)
        preset = get_preset(preset_name_for(config, phantom), config.gain_db)
        geometry = preset.geometry(config.rows, config.cols)
        simulator = BModeSimulator(phantom, preset, geometry=geometry, seed=0)
        other_speckle = [BModeSimulator(phantom, preset, geometry=geometry, seed=seed)
                         for seed in range(1, args.speckle_seeds + 1)]
        tissue = None if args.tissue is None else phantom.tissue_index(args.tissue)

        def tissue_fraction(X_PhI: np.ndarray) -> float:
            return float(np.mean(simulator.tissue_labels(X_PhI) == tissue))

        X_PhI_standard = lowered_to_contact(phantom.target_pose_Ph(), config.press_depth_m)
        standard = simulator.image(X_PhI_standard, float(config.expert.contact_force_N))
        across_plane = None
        if args.across_plane_mm:
            moved = [moved_along_axis(X_PhI_standard, 1, mm * 1e-3) for mm in args.across_plane_mm]
            images = np.stack([simulator.image(X, float(config.expert.contact_force_N)) for X in moved])
            raw = scorer.raw_score(images)
            calibrated = raw if scorer.calibration is None else apply_calibration(raw, scorer.calibration)
            across_plane = {"offsets_mm": list(args.across_plane_mm), "rewards": [float(v) for v in calibrated],
                            "raw_rewards": [float(v) for v in raw]}
            if tissue is not None:
                across_plane["tissue_fraction"] = [tissue_fraction(X) for X in moved]
        X_WPh = None
        if config.mode == "station":  # Drake only here: a kinematic recording's poses are in Ph already
            from sonographer.demos.station_recording import station_scenario
            from sonographer.diagrams.station import phantom_pose_in_world

            X_WPh = phantom_pose_in_world(station_scenario(config))
        rows = []
        for k in range(config.count):
            name = f"{phantom.name}_{k:02d}"
            if name not in demos:
                raise SonographerError(f"{args.demos} lists {config.count} demonstrations but {name} is missing")
            plan = plan_recorded_demonstration(config, phantom, k)
            X_PhI_end = lowered_to_contact(plan.X_PhI[-1], config.press_depth_m)
            end = simulator.image(X_PhI_end, float(plan.contact_force_N[-1]))
            r = scorer.score(np.stack([demos[name].frames[-1], end, standard]))
            row = {"name": name, "station_last": float(r[0]), "kinematic_end": float(r[1]),
                   "kinematic_standard": float(r[2])}
            row["plan_vs_standard_mm"], row["plan_vs_standard_deg"] = pose_offset(X_PhI_standard, np.eye(4),
                                                                                  X_PhI_end)
            X_PhI_recorded = demos[name].X_RefI[-1]
            if X_WPh is not None:
                row["station_vs_plan_mm"], row["station_vs_plan_deg"] = pose_offset(X_PhI_end, X_WPh,
                                                                                    X_PhI_recorded)
                X_PhI_recorded = np.linalg.inv(X_WPh) @ X_PhI_recorded
            forces = demos[name].contact_force_N
            force = float(forces[-1] if forces is not None else plan.contact_force_N[-1])
            offsets_mm = [0.0, *args.along_beam_mm]
            r = scorer.score(np.stack([simulator.image(moved_along_beam(X_PhI_recorded, mm * 1e-3), force)
                                       for mm in offsets_mm]))
            row["at_recorded"] = float(r[0])
            if tissue is not None:
                row["tissue_fraction"] = tissue_fraction(X_PhI_recorded)
            row["along_beam"] = {"offsets_mm": list(args.along_beam_mm), "rewards": [float(v) for v in r[1:]]}
            if other_speckle:
                r = scorer.score(np.stack([sim.image(X_PhI_recorded, force) for sim in other_speckle]))
                row["other_speckle"] = {"seeds": list(range(1, args.speckle_seeds + 1)),
                                        "rewards": [float(v) for v in r], "mean": float(r.mean()),
                                        "std": float(r.std(ddof=1)) if r.size > 1 else 0.0}
            rows.append(row)
    except SonographerError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (KeyError, TypeError, ValueError) as error:  # a demos.json from another tool or version
        print(f"error: {listing} is not a recording listing of sonographer demos record ({error!r})", file=sys.stderr)
        return 2
    print(f"{'demonstration':24s} {'station last':>12s} {'kinematic end':>14s} {'kinematic standard':>19s}"
          f" {'at recorded':>12s}   along the beam ({', '.join(f'{v:+g}' for v in args.along_beam_mm)} mm)"
          "   plan - standard (x, y, z mm; deg)   last pose - planned (x, y, z mm; deg)"
          + (f"   {args.tissue} fraction" if tissue is not None else ""))
    for row in rows:
        pose = "   " + offset_text(row["plan_vs_standard_mm"], row["plan_vs_standard_deg"])
        if "station_vs_plan_mm" in row:
            pose += "   " + offset_text(row["station_vs_plan_mm"], row["station_vs_plan_deg"])
        along = " ".join(f"{v:.3f}" for v in row["along_beam"]["rewards"])
        speckle = ""
        if "other_speckle" in row:
            speckle = f"   other speckle {row['other_speckle']['mean']:.3f} +- {row['other_speckle']['std']:.3f} (sd)"
        fraction = f"   {row['tissue_fraction']:.4f}" if "tissue_fraction" in row else ""
        print(f"{row['name']:24s} {row['station_last']:12.3f} {row['kinematic_end']:14.3f} "
              f"{row['kinematic_standard']:19.3f} {row['at_recorded']:12.3f}   {along}{pose}{speckle}{fraction}")
    if across_plane is not None:
        print("standard pose moved out of plane (y_I mm: calibrated / raw): " + " ".join(
            f"{mm:+g}: {r:.3f} / {raw:.3f}" for mm, r, raw in
            zip(across_plane["offsets_mm"], across_plane["rewards"], across_plane["raw_rewards"])))
    if across_plane is not None and tissue is not None:
        print(f"{args.tissue} fraction out of plane: " + " ".join(
            f"{mm:+g}: {v:.4f}" for mm, v in zip(across_plane["offsets_mm"], across_plane["tissue_fraction"])))
    if args.report:
        report = {"model": args.model, "demos": args.demos, "demonstrations": rows}
        if tissue is not None:
            report["tissue"] = args.tissue
        if across_plane is not None:
            report["standard_across_plane"] = across_plane
        write_json_report(args.report, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
