"""``sonographer bench plan``: the coarse planner's speed on a default volume.

The default volume comes from a kinematic sweep (no physics: the probe follows the eq. 13 path at a
fixed depth) of a built-in phantom, imaged with the B-mode simulator and compounded like the real
sweep; then the paper's grid is planned on it and the time per virtual image is split into slicing
and reward scoring.  The paper's figures to beat: 52 ms to simulate and 11 ms to score one image.
"""

from __future__ import annotations

import os
import time

import numpy as np

from sonographer.geometry import PROBE_WIDTH_M, ImageGeometry, probe_pose_from_vector, probe_vector_from_pose
from sonographer.imaging.presets import default_preset_name
from sonographer.planning.config import CoarsePlannerConfig
from sonographer.planning.scan_path import plan_scan_path

PAPER_MS_PER_IMAGE = 52.0 + 11.0


def kinematic_sweep(phantom_name: str = "vessel_seen", region_mm=((60.0, -30.0), (-60.0, -30.0), (-60.0, 10.0)),
                    geometry: ImageGeometry | None = None, preset: str | None = None, step_m: float = 0.0004,
                    depth_m: float = 0.0015, overlap_m: float = 0.005, seed: int = 0):
    """A tracked sweep (reference frame Ph) of ``phantom_name`` along the eq. 13 path, no robot.

    Args:
        region_mm: three (x, y) surface points in Ph, mm.
        geometry: live image geometry (default 128 x 128 at the preset's depth).
        preset: imaging preset (default: "vascular" for vessels, "exvivo" for organs).
        step_m: distance between frames along the lines, m.
        depth_m: how far the probe face is pressed below the surface, m.
    Returns:
        (TrackedSequence, ScanPath).
    """
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.tracked.sequence import TrackedSequence

    phantom = get_phantom(phantom_name)
    preset = preset or default_preset_name(phantom.kind)
    depth = get_preset(preset).depth_m
    geometry = geometry or ImageGeometry(depth_m=depth, rows=128, cols=128)
    sim = BModeSimulator(phantom, preset, geometry=geometry, seed=seed)
    pts = [np.array([p[0] * 1e-3, p[1] * 1e-3, 0.0]) for p in region_mm]
    path = plan_scan_path(pts[0], pts[1], pts[2], PROBE_WIDTH_M, overlap_m)
    poses = []
    for start, end in path.lines:
        n = max(2, int(np.ceil(np.linalg.norm(end - start) / step_m)) + 1)
        for s in np.linspace(0.0, 1.0, n):
            p = start + s * (end - start)
            poses.append(probe_pose_from_vector(p[0], p[1], -depth_m, rz=path.rz))
    poses = np.array(poses)
    frames = np.stack([sim.image(X, 5.0) for X in poses])
    seq = TrackedSequence.from_probe_poses(frames, poses, geometry, np.arange(len(poses)) * 0.02,
                                           metadata={"source": "kinematic sweep", "phantom": phantom_name})
    return seq, path


def bench_plan(model: str | None = None, phantom_name: str = "vessel_seen", progress: bool = False,
               config: CoarsePlannerConfig | None = None) -> dict:
    """Builds the default volume, runs the coarse planner with the paper's grid, returns the figures."""
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.models.scoring import RewardScorer, default_checkpoint
    from sonographer.planning.coarse import coarse_plan_volume, model_input_size, slice_geometry
    from sonographer.tracked.compounding import CompoundingConfig, compound

    phantom = get_phantom(phantom_name)
    path = model or default_checkpoint(phantom.kind)
    scorer = RewardScorer.from_checkpoint(path)
    t0 = time.perf_counter()
    seq, _ = kinematic_sweep(phantom_name)
    sweep_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    volume = compound(seq, CompoundingConfig(spacing_m=(5e-4, 5e-4, 5e-4)))
    compound_s = time.perf_counter() - t0
    depth = seq.pixel_spacing_m[1] * seq.image_shape[0]
    config = config or CoarsePlannerConfig()
    result = coarse_plan_volume(volume, scorer.score, slice_geometry(scorer.image_shape, depth), config,
                                surface_z_m=float(np.median(seq.X_RefProbe[:, 2, 3])), progress=progress,
                                input_size=model_input_size(scorer))
    n = result.n_images
    t = result.timings_s
    plan_ms = 1e3 * t["total"] / n
    return {
        "phantom": phantom_name, "model": str(path), "image_shape": list(scorer.image_shape),
        "volume_shape_xyz": list(volume.shape_xyz), "sweep_frames": len(seq),
        "network_input": list(model_input_size(scorer) or ()), "slice_shape": list(result.slice_shape),
        "n_images": n, "coarse_plan_s": t["total"],
        "slice_ms_per_image": 1e3 * t["slice"] / n, "reward_ms_per_image": 1e3 * t["score"] / n,
        "plan_ms_per_image": plan_ms, "paper_ms_per_image": PAPER_MS_PER_IMAGE,
        "speedup_vs_paper": PAPER_MS_PER_IMAGE / plan_ms,
        "grid": {"xy_step_mm": config.xy_step_mm, "rz_step_deg": config.rz_step_deg,
                 "rx_range_deg": [config.rx_min_deg, config.rx_max_deg], "rx_step_deg": config.rx_step_deg},
        "sweep_s": sweep_s, "compounding_s": compound_s,
        "load_average_1min": os.getloadavg()[0], "cpu_count": os.cpu_count(),
    }


def bench_fine_search(score, phantom_name: str = "vessel_seen", strategies=("grid", "pattern", "golden"),
                      n_starts: int = 5, start_error_mm: float = 6.0, start_error_deg: float = 6.0,
                      geometry: ImageGeometry | None = None, seed: int = 0, fine=None) -> dict:
    """Fine-search strategies on the live-image reward without the robot (kinematic).

    From ``n_starts`` random coarse poses around the phantom's ground truth (uniform within
    +-``start_error_mm`` in x, y and +-``start_error_deg`` in R_z, R_x), every strategy searches the
    reward of B-mode images simulated at the visited poses (probe face 1.5 mm into the surface, 5 N);
    returns moves and final errors per strategy and their means.

    Args:
        score: ``uint8 (B, rows, cols) -> (B,)`` rewards.
        geometry: image geometry (default 128 x 128 at the preset's depth).
        fine: a FineSearchConfig to copy the box and steps from (default: the paper's).
    """
    import dataclasses

    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.planning.config import FineSearchConfig
    from sonographer.planning.fine_search import offset_pose, run_fine_search
    from sonographer.planning.metrics import phantom_errors

    phantom = get_phantom(phantom_name)
    preset = default_preset_name(phantom.kind)
    geometry = geometry or ImageGeometry(depth_m=get_preset(preset).depth_m, rows=128, cols=128)
    sim = BModeSimulator(phantom, preset, geometry=geometry, seed=seed)
    truth = probe_vector_from_pose(phantom.target_pose_Ph())
    truth[2] = -0.0015
    rng = np.random.default_rng(seed)
    fine = (fine or FineSearchConfig()).for_kind(phantom.kind)
    out: dict = {"phantom": phantom_name, "n_starts": n_starts, "turn_margin": fine.turn_margin, "strategies": {}}
    starts = []
    for _ in range(n_starts):
        v = truth.copy()
        v[0:2] += rng.uniform(-1, 1, 2) * start_error_mm * 1e-3
        v[5] += np.radians(rng.uniform(-1, 1) * start_error_deg)
        v[3] += np.radians(rng.uniform(-1, 1) * start_error_deg)
        starts.append(v)
    for name in strategies:
        rows = []
        for v in starts:
            def reward_at(offset, v=v):
                return float(score(sim.image(offset_pose(v, offset), 5.0)[None])[0])
            t0 = time.perf_counter()
            search = run_fine_search(dataclasses.replace(fine, strategy=name), reward_at)
            e = phantom_errors(phantom, np.eye(4), offset_pose(v, search.best_offset))
            rows.append({"moves": search.n_moves, "e_d_mm": e.position_m * 1e3,
                         "e_r_deg": float(np.degrees(e.rotation_rad)), "best_reward": search.best_reward,
                         "wall_s": time.perf_counter() - t0})
        out["strategies"][name] = {
            "trials": rows,
            "mean_moves": float(np.mean([r["moves"] for r in rows])),
            "mean_e_d_mm": float(np.mean([r["e_d_mm"] for r in rows])),
            "mean_e_r_deg": float(np.mean([r["e_r_deg"] for r in rows])),
            "worst_e_d_mm": float(np.max([r["e_d_mm"] for r in rows])),
            "worst_e_r_deg": float(np.max([r["e_r_deg"] for r in rows])),
        }
    return out
