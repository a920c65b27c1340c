"""``sonographer image``, ``sonographer bench imaging`` and ``sonographer validate-imaging``.

Examples::

    sonographer image --phantom vessel_seen --pose 0 -12 0 0 0 0 --out vessel.png
    sonographer image --phantom vessel_unseen --pose 0 12 0 0 0 0 --gain-db 48 --out v2star.png
    sonographer image --phantom kidney_seen --pose 0 0 -1 0 5 0 --preset exvivo --force 8 --out k.png
    sonographer bench imaging --report bench_imaging.json
    sonographer validate-imaging --report validate_imaging.json      # needs pymust, minutes
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

from sonographer.cli import _args

MAX_IMAGE_PIXELS = _args.MAX_IMAGE_SIDE
POSE_MARGIN_MM = 50.0
"""How far outside the phantom block (mm, each axis) ``sonographer image --pose`` may place the probe."""
MAX_ANGLE_DEG = 360.0
"""Largest |angle| of ``--pose`` (deg); the tilts rx, ry must also keep the probe pointing down (|.| < 90)."""

"""Largest --rows / --cols of ``sonographer image`` (a larger image does not fit in memory)."""


def register(subparsers) -> None:
    """Adds ``sonographer image`` and ``sonographer validate-imaging``."""
    p = subparsers.add_parser(
        "image", help="synthesize one B-mode image of a phantom at a probe pose",
        description="Synthesize a B-mode image (8-bit PNG) of a built-in phantom for a probe pose given "
                    "in the phantom frame (mm and degrees; see sonographer.geometry for the pose vector).")
    p.add_argument("--phantom", required=True, help="phantom name (see sonographer phantom --list)")
    p.add_argument("--pose", nargs=6, type=_args.FiniteFloat(), required=True, metavar=("X", "Y", "Z", "RX", "RY", "RZ"),
                   help="probe pose in the phantom frame: x y z in mm (z = 0 on the surface, negative "
                        "pressed in), rx ry rz in degrees")
    p.add_argument("--preset", default=None,
                   help="vascular or exvivo (legacy formation, default by phantom kind), scanner_vascular or "
                        "scanner_exvivo (scanner formation; see docs/imaging.md)")
    p.add_argument("--domain-seed", type=int, default=None,
                   help="draw the scanner preset's probe, display and texture settings from the domain "
                        "vocabulary with this seed (needs a scanner_* preset)")
    p.add_argument("--gain-db", type=float, default=None,
                   help="display gain, dB in [0, 120] (default: the preset's 66)")
    p.add_argument("--force", type=float, default=5.0, help="contact force, N (0: no contact; default 5)")
    p.add_argument("--rows", type=int, default=256, help="image rows (default 256)")
    p.add_argument("--cols", type=int, default=256, help="image columns (default 256)")
    p.add_argument("--seed", type=int, default=0, help="speckle seed (default 0)")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--report", default=None, help="write a JSON report here")
    p.set_defaults(func=run_image)

    v = subparsers.add_parser(
        "validate-imaging", help="compare the B-mode model with pymust (SIMUS) on the shared cyst phantom",
        description="Simulate the shared small cyst phantom with pymust (optional extra 'validate') and with "
                    "our model; compare speckle SNR, speckle size and cyst contrast; save a JSON report "
                    "(and optionally a PNG of both envelopes).  Takes minutes.")
    v.add_argument("--scatterers-per-cell", type=float, default=20.0,
                   help="pymust scatterers per resolution cell (default 20; time grows linearly)")
    v.add_argument("--receive-f-number", type=float, default=2.0, help="pymust receive F-number (default 2)")
    v.add_argument("--seed", type=int, default=0, help="seed of pymust's scatterers and our speckle")
    v.add_argument("--figure", default=None, help="write a PNG of both envelope images here")
    v.add_argument("--report", default="validate_imaging.json", help="JSON report (default validate_imaging.json)")
    v.add_argument("--display", action="store_true",
                   help="compare instead at the loop's display size (128 x 128) on the vessel phantom's geometry: "
                        "the scanner formation, pymust resampled to the same pixels and real PLUS frames "
                        "(speckle SNR and widths, lumen contrast, posterior enhancement); --figure draws all three")
    v.add_argument("--real-frames", default=None,
                   help="real B-mode frames for --display (default: the PLUS spine-phantom sequence in the shared data)")
    v.set_defaults(func=run_validate)


def register_bench(bench_subparsers) -> None:
    """Adds ``sonographer bench imaging``."""
    b = bench_subparsers.add_parser(
        "imaging", help="live image time, slicing time and speckle statistics",
        description="Median time of a 256 x 256 live image, batched trilinear slicing time per image, and "
                    "speckle SNR / axial and lateral speckle FWHM (homogeneous region at the focus, before "
                    "log compression) at each preset against the pulse/beam predictions.")
    b.add_argument("--images", type=_args.IntRange(1, 100000, "a count"), default=60, help="live images to time (default 60)")
    b.add_argument("--slices", type=_args.IntRange(1, 4096, "a count"), default=64, help="poses per slicing batch (default 64)")
    b.add_argument("--report", default=None, help="write the JSON report here")
    b.set_defaults(func=run_bench)


# ------------------------------------------------------------------------------------------ image
def run_image(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from sonographer.errors import SonographerError
    from sonographer.geometry import probe_pose_from_vector
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import default_preset_name, get_preset
    from sonographer.reporting import atomic_write_bytes, check_output_path, write_json_report

    phantom = get_phantom(args.phantom)
    if args.gain_db is not None:
        _args.check_value("--gain-db", args.gain_db, _args.gain_db)
    preset_name = args.preset or default_preset_name(phantom.kind)
    if args.domain_seed is not None:
        _args.check_value("--domain-seed", args.domain_seed, _args.seed)
        if get_preset(preset_name).scanner is None:
            raise SonographerError(f"--domain-seed needs a scanner preset (scanner_vascular, scanner_exvivo), "
                                   f"got --preset {preset_name}")
        preset_name = f"{preset_name}_domain_{args.domain_seed}"
    preset = get_preset(preset_name, args.gain_db)
    if not (2 <= args.rows <= MAX_IMAGE_PIXELS and 2 <= args.cols <= MAX_IMAGE_PIXELS):
        raise SonographerError(f"--rows and --cols must be in [2, {MAX_IMAGE_PIXELS}], got {args.rows} x {args.cols}")
    _args.check_memory(_args.IMAGE_WORK_BYTES_PER_PIXEL * args.rows * args.cols,
                       f"a {args.rows} x {args.cols} image")
    if not (np.isfinite(args.force) and args.force >= 0):
        raise SonographerError(f"--force {args.force} must be >= 0 N (0: no contact)")
    _args.check_value("--force", args.force, _args.FiniteFloat(0.0, 1000.0, unit="N"))
    _args.check_value("--seed", args.seed, _args.seed)
    out = check_output_path(args.out, suffixes=(".png",), flag="--out")
    if args.report:
        check_output_path(args.report, [out], suffixes=(".json",), flag="--report")
    check_pose(args.pose, phantom)
    x, y, z, rx, ry, rz = args.pose
    X_PhI = probe_pose_from_vector(x / 1e3, y / 1e3, z / 1e3, np.deg2rad(rx), np.deg2rad(ry), np.deg2rad(rz))
    sim = BModeSimulator(phantom, preset, geometry=preset.geometry(args.rows, args.cols), seed=args.seed)
    t0 = time.perf_counter()
    image = sim.image(X_PhI, args.force)
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise SonographerError(f"cannot encode {out} as PNG")
    atomic_write_bytes(out, png.tobytes())
    report = {"command": "image", "phantom": phantom.name, "preset": preset.name, "gain_db": preset.gain_db,
              "pose_mm_deg": list(args.pose), "contact_force_N": args.force, "rows": args.rows,
              "cols": args.cols, "seed": args.seed, "domain_seed": args.domain_seed,
              "formation": "legacy" if preset.scanner is None else "scanner", "image_ms": elapsed_ms, "mean_grey": float(image.mean()),
              "out": str(out)}
    if args.report:
        write_json_report(args.report, report)
    print(f"wrote {out} ({args.rows} x {args.cols}, {phantom.name}, {preset.name}, gain {preset.gain_db:g} dB, "
          f"mean grey {image.mean():.1f}, {elapsed_ms:.1f} ms)")
    return 0


def check_pose(pose_mm_deg, phantom) -> None:
    """SonographerError unless the probe pose (x, y, z mm; rx, ry, rz deg, phantom frame) lies within
    :data:`POSE_MARGIN_MM` of the phantom block, tilts the probe less than 90 deg from pointing down and
    names angles no larger than :data:`MAX_ANGLE_DEG`."""
    from sonographer.errors import SonographerError

    L, W, H = (float(v) * 1e3 for v in phantom.box_size_m)
    x, y, z, rx, ry, rz = pose_mm_deg
    m = POSE_MARGIN_MM
    for name, value, low, high in (("x", x, -L / 2 - m, L / 2 + m), ("y", y, -W / 2 - m, W / 2 + m),
                                   ("z", z, -H - m, m)):
        if not low <= value <= high:
            raise SonographerError(f"--pose {name} = {value:g} mm is more than {m:g} mm outside phantom "
                                   f"{phantom.name} ({name} in [{low + m:g}, {high - m:g}] mm); the probe would "
                                   "see nothing")
    for name, value in (("rx", rx), ("ry", ry)):
        if not abs(value) < 90.0:
            raise SonographerError(f"--pose {name} = {value:g} deg: the probe must point down (|{name}| < 90 deg)")
    if abs(rz) > MAX_ANGLE_DEG:
        raise SonographerError(f"--pose rz = {rz:g} deg: give a yaw in [-{MAX_ANGLE_DEG:g}, {MAX_ANGLE_DEG:g}] deg")


# ------------------------------------------------------------------------------------------ bench
def run_bench(args: argparse.Namespace) -> int:
    import numpy as np

    from sonographer.errors import SonographerError
    from sonographer.geometry import ImageGeometry, probe_pose_from_vector
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.slicing import VolumeSlicer
    from sonographer.imaging.speckle import speckle_at_focus
    from sonographer.reporting import write_json_report
    from sonographer.tracked.volume import Volume

    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    from tqdm import tqdm

    if args.images < 1 or args.slices < 1:
        raise SonographerError(f"--images {args.images} and --slices {args.slices} must be at least 1")
    if args.report:
        from sonographer.reporting import check_output_path

        check_output_path(args.report, suffixes=(".json",), flag="--report")
    rng = np.random.default_rng(0)
    sim = BModeSimulator("vessel_seen", "vascular")
    poses = [probe_pose_from_vector(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.002, 0.0),
                                    rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-np.pi, np.pi))
             for _ in range(args.images)]
    sim.image(poses[0])
    times, cpu = [], []
    for X in tqdm(poses, desc="live images", file=sys.stderr, leave=False):
        t0, c0 = time.perf_counter(), time.process_time()
        sim.image(X, 5.0)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    live_ms = statistics.median(times)
    # Slicing: a B-mode-sized uint8 volume (0.3 mm voxels, 150 x 110 x 60 mm) and batches of poses.
    shape = (200, 367, 500)
    data = rng.integers(0, 255, shape, dtype=np.uint8)
    volume = Volume(data, origin_m=np.array([-0.075, -0.055, -0.06]), spacing_m=np.full(3, 0.3e-3),
                    covered=np.ones(shape, dtype=bool))
    geometry = ImageGeometry(depth_m=0.05)
    n = args.slices
    vertical = np.stack([probe_pose_from_vector(rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), 0.0,
                                                0.0, 0.0, rng.uniform(-np.pi, np.pi)) for _ in range(n)])
    oblique = np.stack([probe_pose_from_vector(rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), 0.0,
                                               rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
                                               rng.uniform(-np.pi, np.pi)) for _ in range(n)])
    t0 = time.perf_counter()
    slicer = VolumeSlicer(volume)
    slicer_build_ms = (time.perf_counter() - t0) * 1e3
    slicer.slice(vertical[:2], geometry)
    t0, c0 = time.perf_counter(), time.process_time()
    slicer.slice(vertical, geometry)
    slice_ms = (time.perf_counter() - t0) * 1e3 / n
    slice_cpu_ms = (time.process_time() - c0) * 1e3 / n
    t0 = time.perf_counter()
    slicer.slice(oblique, geometry)
    oblique_ms = (time.perf_counter() - t0) * 1e3 / n
    from sonographer.imaging.scanner import time_scanner_images

    scanner_times = {n: time_scanner_images(n, n, images=min(args.images, 60)) for n in (128, 256)}
    speckle = {name: speckle_at_focus(name) for name in tqdm(("vascular", "exvivo"), desc="speckle",
                                                              file=sys.stderr, leave=False)}
    report = {
        "command": "bench imaging",
        "live_image_ms": live_ms,
        "live_image_ms_p90": float(np.percentile(times, 90)),
        "live_image_cpu_ms": statistics.median(cpu),
        "live_image_shape": [sim.geometry.rows, sim.geometry.cols],
        "live_image_ms_128": scanner_times[128]["wall_ms"],
        "live_image_ms_256": scanner_times[256]["wall_ms"],
        "live_image_cpu_ms_128": scanner_times[128]["cpu_ms"],
        "live_image_cpu_ms_256": scanner_times[256]["cpu_ms"],
        "slice_ms_per_image": slice_ms,
        "slice_cpu_ms_per_image": slice_cpu_ms,
        "slice_ms_per_image_oblique": oblique_ms,
        "slicer_build_ms": slicer_build_ms,
        "slice_batch": n,
        "slice_volume_shape_zyx": list(shape),
        "speckle_snr": speckle["vascular"]["speckle_snr"],
        "speckle_fwhm_axial_mm": speckle["vascular"]["speckle_fwhm_axial_mm"],
        "speckle_fwhm_lateral_mm": speckle["vascular"]["speckle_fwhm_lateral_mm"],
        "speckle_by_preset": speckle,
        "targets": {"live_image_ms": 20.0, "live_image_ms_128": 3.0, "live_image_ms_256": 8.0, "slice_ms_per_image": 2.0, "speckle_snr": [1.81, 2.01],
                    "speckle_fwhm_relative_error": 0.25},
        "load_average_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
    }
    print(f"live 256 x 256 image: {live_ms:.1f} ms median wall, {report['live_image_cpu_ms']:.1f} ms CPU "
          "(target <= 20)")
    print(f"scanner formation, all effects: 128 x 128 {report['live_image_ms_128']:.1f} ms (target <= 3), "
          f"256 x 256 {report['live_image_ms_256']:.1f} ms (target <= 8) median wall")
    print(f"slicing: {slice_ms:.2f} ms per image vertical planes ({slice_cpu_ms:.2f} ms CPU), {oblique_ms:.2f} ms "
          f"oblique (target <= 2)")
    for name, s in speckle.items():
        print(f"{name}: speckle SNR {s['speckle_snr']:.3f}; FWHM axial {s['speckle_fwhm_axial_mm']:.3f} mm "
              f"(predicted {s['predicted_fwhm_axial_mm']:.3f}), lateral {s['speckle_fwhm_lateral_mm']:.3f} mm "
              f"(predicted {s['predicted_fwhm_lateral_mm']:.3f})")
    print(f"load average {report['load_average_1min']:.2f} on {os.cpu_count()} cores")
    if args.report:
        write_json_report(args.report, report)
    return 0


# --------------------------------------------------------------------------------------- validate
def run_validate(args: argparse.Namespace) -> int:
    from sonographer.imaging import validation as val
    from sonographer.reporting import check_output_path, write_json_report

    import math

    from sonographer.errors import SonographerError

    for flag, value in (("--scatterers-per-cell", args.scatterers_per_cell),
                        ("--receive-f-number", args.receive_f_number)):
        if not (math.isfinite(value) and value > 0):
            raise SonographerError(f"{flag} {value} must be a positive number")
    _args.check_value("--seed", args.seed, _args.seed)
    report_path = check_output_path(args.report, suffixes=(".json",), flag="--report")
    if args.figure:
        check_output_path(args.figure, [report_path], suffixes=(".png",), flag="--figure")
    if args.display:
        return _run_validate_display(args, report_path)
    config = val.ValidationConfig(scatterers_per_cell=args.scatterers_per_cell,
                                  receive_f_number=args.receive_f_number, seed=args.seed)
    x, z = val.grid(config)
    ours_env, ours_s = val.run_ours(config, seed=args.seed)
    ours = val.measure(ours_env, x, z)
    print(f"ours: {ours_s:.1f} s, {ours}", file=sys.stderr)
    print("running pymust (minutes) ...", file=sys.stderr)
    theirs_env, theirs_s, n_scatterers = val.run_pymust(config)
    theirs = val.measure(theirs_env, x, z)
    comparison = val.compare(ours, theirs)
    preset = val.matched_preset(config)
    from importlib.metadata import version

    report = {"command": "validate-imaging", "config": val.config_dict(config), "pymust_version": version("pymust"),
              "pymust_scatterers": n_scatterers, "pymust_seconds": theirs_s, "ours_seconds": ours_s,
              "matched_preset": {"center_frequency_hz": preset.center_frequency_hz,
                                 "fractional_bandwidth_two_way": preset.fractional_bandwidth,
                                 "f_number": preset.f_number,
                                 "predicted_fwhm_axial_mm": preset.axial_fwhm_m() * 1e3,
                                 "predicted_fwhm_lateral_mm": preset.lateral_fwhm_m() * 1e3},
              "ours": ours, "pymust": theirs, "comparison": comparison,
              "all_within_25_percent": all(v["within_tolerance"] for k, v in comparison.items()
                                           if k != "cyst_contrast_db"),
              "load_average_1min": os.getloadavg()[0]}
    if args.figure:
        _validation_figure(args.figure, x, z, ours_env, theirs_env)
        report["figure"] = args.figure
    write_json_report(report_path, report)
    for key, v in comparison.items():
        if key == "cyst_contrast_db":
            print(f"cyst contrast: ours {v['ours']:.1f} dB, pymust {v['pymust']:.1f} dB")
        else:
            print(f"{key}: ours {v['ours']:.3f}, pymust {v['pymust']:.3f} ({100 * v['relative_difference']:+.0f} %)")
    print(f"report: {report_path}")
    return 0


def _validation_figure(path, x, z, ours, theirs) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sonographer.reporting import atomic_write_bytes

    fig, axes = plt.subplots(1, 2, figsize=(8, 5))
    extent = [x[0] * 1e3, x[-1] * 1e3, z[-1] * 1e3, z[0] * 1e3]
    for ax, env, title in zip(axes, (ours, theirs), ("sonographer", "pymust (SIMUS)")):
        db = 20 * np.log10(env / np.median(env) + 1e-9)
        ax.imshow(db, cmap="gray", vmin=-40, vmax=10, extent=extent, aspect="equal")
        ax.set_title(title)
        ax.set_xlabel("x (mm)")
    axes[0].set_ylabel("depth (mm)")
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _run_validate_display(args: argparse.Namespace, report_path) -> int:
    """``validate-imaging --display``: ours, pymust and real frames at the display size."""
    from pathlib import Path

    import numpy as np

    from sonographer.errors import DataError
    from sonographer.imaging import display_validation as dv
    from sonographer.reporting import write_json_report

    real_path = Path(args.real_frames) if args.real_frames else _default_real_frames()
    if not real_path.is_file():
        raise DataError(f"real frames {real_path} not found; pass --real-frames FILE (.mha / .nrrd B-mode frames)")
    config = dv.DisplayValidationConfig(scatterers_per_cell=args.scatterers_per_cell,
                                        receive_f_number=args.receive_f_number, seed=args.seed)
    _, _, x, z = dv.display_window(config)
    ours_env, ours_stack = dv.run_ours_display(config)
    per_seed = [dv.measure_display(e, x, z) for e in ours_stack]
    ours = {k: float(np.mean([m[k] for m in per_seed])) for k in per_seed[0]}
    real, real_env = dv.real_frames_statistics(real_path, config.real_dynamic_range_db)
    print(f"ours: {ours}", file=sys.stderr)
    print("running pymust (minutes) ...", file=sys.stderr)
    theirs_env, theirs_s, n_scatterers = dv.run_pymust_display(config, progress=lambda m: print(m, file=sys.stderr))
    theirs = dv.measure_display(theirs_env, x, z)
    comparison = dv.compare_display(ours, theirs)
    report = {"command": "validate-imaging --display",
              "config": {k: getattr(config, k) for k in dv.DisplayValidationConfig.__dataclass_fields__},
              "ours": ours, "ours_seeds": len(per_seed), "pymust": theirs, "pymust_scatterers": n_scatterers,
              "pymust_seconds": theirs_s, "real": real, "real_frames": str(real_path),
              "ours_homogeneous": dv.ours_homogeneous_statistics(), "comparison": comparison,
              "all_within_targets": all(v["within_tolerance"] for v in comparison.values())}
    if args.figure:
        _display_figure(args.figure, x, z, ours_env, theirs_env, real_env)
        report["figure"] = args.figure
    write_json_report(report_path, report)
    for key, v in comparison.items():
        d = v.get("relative_difference")
        print(f"{key}: ours {v['ours']:.3f}, pymust {v['pymust']:.3f} "
              + (f"({100 * d:+.0f} %)" if d is not None else f"({v['difference_db']:+.1f} dB)"))
    print(f"real frames: SNR {real['speckle_snr']:.2f}, FWHM axial {real['speckle_fwhm_axial_mm']:.2f} mm, "
          f"lateral {real['speckle_fwhm_lateral_mm']:.2f} mm at the display pixel size")
    print(f"report: {report_path}")
    return 0


def _default_real_frames():
    from pathlib import Path

    import os

    here = Path(__file__).resolve()
    candidates = [Path(os.environ["SONOGRAPHER_SHARED_DATA"])] if os.environ.get("SONOGRAPHER_SHARED_DATA") else []
    candidates += [p / "shared" / "data" for p in here.parents]
    for c in candidates:
        f = c / "plus" / "SpinePhantomFreehand.igs.mha"
        if f.is_file():
            return f
    return Path("SpinePhantomFreehand.igs.mha")


def _display_figure(path, x, z, ours, theirs, real) -> None:
    """Side by side: ours, pymust and the real window, each at the display pixel size, dB re its median."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sonographer.reporting import atomic_write_bytes

    fig, axes = plt.subplots(1, 3, figsize=(9, 3.6))
    extent = [x[0] * 1e3, x[-1] * 1e3, z[-1] * 1e3, z[0] * 1e3]
    rz, rx = real.shape[0] * 0.050 / 128 * 1e3, real.shape[1] * 0.0375 / 128 * 1e3
    for ax, env, title, ext in ((axes[0], ours, "scanner formation", extent), (axes[1], theirs, "pymust (SIMUS)", extent),
                                (axes[2], real, "real (PLUS spine phantom)", [0, rx, rz, 0])):
        db = 20 * np.log10(env / np.median(env) + 1e-9)
        ax.imshow(db, cmap="gray", vmin=-30, vmax=10, extent=ext, aspect="equal", interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x (mm)")
    axes[0].set_ylabel("depth (mm)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
