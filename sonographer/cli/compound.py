"""``sonographer compound``, ``sonographer compare-volumes`` and ``sonographer bench compound``.

Examples::

    sonographer compound --sweep SpinePhantomFreehand.igs.mha \\
        --config PlusDeviceSet_VolumeReconstructionOnly_SpinePhantom_LN_MAXI.xml --out spine.mha --report r.json
    sonographer compound --sweep sweep.igs.mha --spacing 0.3 --interpolation nearest --compounding mean \\
        --fill-holes stick --out sweep.nrrd
    sonographer compare-volumes spine.mha vtkVolumeReconstructorTestLNMAXIvolumeRef.mha --report cmp.json
    sonographer bench compound --repeats 5 --report bench_compound.json
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

from sonographer.cli import _args

FILL_METHODS = ("config", "off", "stick", "distance", "nearest", "gaussian")


def register(subparsers) -> None:
    """Adds ``sonographer compound`` and ``sonographer compare-volumes``."""
    parser = subparsers.add_parser(
        "compound", help="compound a tracked sweep (PLUS sequence file) into a 3-D volume like PLUS does",
        description="Read a PLUS sequence (.igs.mha/.igs.nrrd/.seq.nrrd), resolve ImageToReference (ImageToProbe "
                    "from --config), paste every pixel into PLUS's output grid (fixed-point, same rounding "
                    "as PLUS), optionally fill holes, write the volume (.mha/.nrrd, mm) and a JSON report. "
                    "Options given on the command line override the config's VolumeReconstruction element.")
    parser.add_argument("--sweep", required=True, help="tracked sequence file (.igs.mha, .igs.nrrd, .seq.nrrd)")
    parser.add_argument("--config", default=None,
                        help="PLUS device-set XML (ImageToProbe calibration, VolumeReconstruction settings)")
    parser.add_argument("--spacing", type=_args.FiniteFloat(0.01, 100.0, unit="mm"), default=None, metavar="MM",
                        help="isotropic output voxel size, mm (default: the config's OutputSpacing, else 0.5)")
    parser.add_argument("--interpolation", choices=("linear", "nearest"), default=None,
                        help="pixel splat (default: the config's, else linear)")
    parser.add_argument("--compounding", choices=("mean", "maximum", "latest"), default=None,
                        help="how overlapping pixels combine (default: the config's, else maximum)")
    parser.add_argument("--fill-holes", choices=FILL_METHODS, default="config", metavar="METHOD",
                        help="hole filling: config (the config's HoleFilling, default), off, stick (PLUS STICK, "
                             "length 9), distance (inverse-distance 5^3 kernel), nearest (nearest known voxels, "
                             "5^3), gaussian (5^3, sigma 0.667 voxel)")
    parser.add_argument("--clip", type=_args.non_negative_int, nargs=4, default=None, metavar=("X", "Y", "W", "H"),
                        help="clip rectangle in pixels: origin column, row, width, height")
    parser.add_argument("--reference-frame", default=None,
                        help="PLUS reference coordinate frame (default: the config's, else Reference)")
    parser.add_argument("--out", required=True, help="output volume (.mha or .nrrd; origin/spacing in mm)")
    parser.add_argument("--mask-out", default=None, metavar="PATH",
                        help="also write the covered-voxel mask (uint8 label volume, 1 = covered) here")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_compound_command)

    compare = subparsers.add_parser(
        "compare-volumes", help="fraction of identical voxels and of voxels within +-2 grey levels",
        description="Compare two volumes on the same grid voxel by voxel (PLUS's and IGSIO's test measures).")
    compare.add_argument("a", help="first volume (.mha/.nrrd)")
    compare.add_argument("b", help="second volume (.mha/.nrrd)")
    compare.add_argument("--tolerance", type=_args.IntRange(0, 255, "a grey-level tolerance"), default=2, help="grey-level tolerance (default 2)")
    compare.add_argument("--report", default=None, help="write the JSON report here")
    compare.set_defaults(func=run_compare_command)


def register_bench(bench_subparsers) -> None:
    """Adds ``sonographer bench compound``."""
    parser = bench_subparsers.add_parser(
        "compound", help="time compounding the 21-frame PLUS spine sweep (and check it against PLUS)")
    parser.add_argument("--data", default=None,
                        help="folder with the PLUS test data (default: $SONOGRAPHER_SHARED_DATA/plus, "
                             "else ../shared/data/plus next to the repository)")
    parser.add_argument("--configs", nargs="+", default=["LN_MAXI", "NN_MEAN"],
                        help="PLUS test configs to time (default: LN_MAXI NN_MEAN)")
    parser.add_argument("--repeats", type=_args.IntRange(1, 100, "a count"), default=3, help="timed runs per config (default 3)")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.set_defaults(func=run_bench_command)


def _hole_filling(method: str, from_config):
    from sonographer.tracked.compounding_config import HoleFillingElement

    if method == "config":
        return from_config
    return {
        "off": (),
        "stick": (HoleFillingElement(type="STICK", stick_length_limit=9, number_of_sticks=1),),
        "distance": (HoleFillingElement(type="DISTANCE_WEIGHT_INVERSE", size=5, min_known_ratio=0.05),),
        "nearest": (HoleFillingElement(type="NEAREST_NEIGHBOR", size=5, min_known_ratio=0.0),),
        "gaussian": (HoleFillingElement(type="GAUSSIAN", size=5, stdev=0.6667, min_known_ratio=0.05),),
    }[method]


def build_config(args, device_set):
    """The compounding config from the PLUS config (if any) and the command-line overrides."""
    from sonographer.tracked.compounding_config import CompoundingConfig
    from sonographer.tracked.plus_config import config_from_plus

    if device_set is not None and device_set.reconstruction is not None:
        config = config_from_plus(device_set)
    else:
        config = CompoundingConfig()
    overrides = {}
    if args.spacing is not None:
        if not args.spacing > 0:
            from sonographer.errors import ConfigError

            raise ConfigError(f"--spacing must be positive, got {args.spacing}")
        overrides["spacing_m"] = (args.spacing / 1000.0,) * 3
        overrides["output_origin_m"] = None
        overrides["output_size"] = None
    if args.interpolation is not None:
        overrides["interpolation"] = args.interpolation
    if args.compounding is not None:
        overrides["compounding"] = args.compounding
    if args.clip is not None:
        x, y, w, h = args.clip
        if x < 0 or y < 0 or w < 1 or h < 1:
            from sonographer.errors import ConfigError

            raise ConfigError(f"--clip {x} {y} {w} {h}: the origin must be >= 0 and the width and height >= 1 px")
        overrides["clip_origin_px"], overrides["clip_size_px"] = (x, y), (w, h)
    overrides["hole_filling"] = tuple(_hole_filling(args.fill_holes, config.hole_filling))
    from dataclasses import replace

    return replace(config, **overrides)


def _load_avg() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def run_compound_command(args) -> int:
    """Handler of ``sonographer compound``."""
    from sonographer.reporting import check_output_path, write_json_report
    from sonographer.tracked.compounding import compound
    from sonographer.tracked.plus_config import read_plus_config
    from sonographer.tracked.sequence import read_sequence
    from sonographer.tracked.volume import write_covered_mask, write_volume

    inputs = [args.sweep] + ([args.config] if args.config else [])
    check_output_path(args.out, inputs)
    if args.mask_out:
        check_output_path(args.mask_out, inputs + [args.out])
    if args.report:
        check_output_path(args.report, inputs + [args.out] + ([args.mask_out] if args.mask_out else []))
    start = time.perf_counter()
    device_set = read_plus_config(args.config) if args.config else None
    seq = read_sequence(args.sweep, config=device_set, reference_frame=args.reference_frame)
    read_s = time.perf_counter() - start
    config = build_config(args, device_set)
    volume = compound(seq, config, progress=not args.no_progress and sys.stderr.isatty())
    write_volume(volume, args.out, inputs=inputs)
    if args.mask_out:
        write_covered_mask(volume, args.mask_out, inputs=tuple(inputs))
    meta = volume.metadata
    report = {
        "command": "compound", "sweep": args.sweep, "config_file": args.config, "out": args.out,
        "mask_out": args.mask_out,
        "frames_in_file": seq.metadata["frames_in_file"], "frames_compounded": meta["frames_compounded"],
        "frames_skipped": seq.metadata["skipped_count"], "skipped_frame_indices": seq.metadata["skipped_frames"],
        "transform_chain": seq.metadata["transform_chain"],
        "settings": config.to_dict(), "grid_size": meta["grid_size"], "origin_mm": meta["origin_mm"],
        "spacing_mm": (volume.spacing_m * 1000).tolist(),
        "covered_fraction": volume.covered_fraction(), "nonzero_fraction": float((volume.data > 0).mean()),
        "holes_filled": meta["holes_filled"], "pixels_inside": meta["pixels_inside"],
        "read_s": read_s, "compound_s": meta["compound_s"], "compound_cpu_s": meta["compound_cpu_s"],
        "load_average": _load_avg(),
    }
    nx, ny, nz = meta["grid_size"]
    print(f"compounded {meta['frames_compounded']} frames ({seq.metadata['skipped_count']} skipped) into "
          f"{nx} x {ny} x {nz} voxels of {1000 * volume.spacing_m[0]:g} mm "
          f"({config.interpolation}, {config.compounding}, holes filled: {meta['holes_filled']}) "
          f"in {meta['compound_s']:.2f} s -> {args.out}")
    if args.report:
        write_json_report(args.report, report)
    return 0


def run_compare_command(args) -> int:
    """Handler of ``sonographer compare-volumes``; exit code 1 where the grids differ."""
    from sonographer.reporting import check_output_path, write_json_report
    from sonographer.tracked.volume import compare_volumes, read_volume

    if args.tolerance < 0:
        from sonographer.errors import SonographerError

        raise SonographerError(f"--tolerance {args.tolerance} must be >= 0 grey levels")
    if args.report:
        check_output_path(args.report, [args.a, args.b])
    a, b = read_volume(args.a), read_volume(args.b)
    result = compare_volumes(a, b, tolerance=args.tolerance)
    report = {"command": "compare-volumes", "a": args.a, "b": args.b, **result}
    if args.report:
        write_json_report(args.report, report)
    if not result["same_grid"]:
        print(f"grids differ: {args.a} is {result['size_a']} voxels, {args.b} is {result['size_b']}; "
              "cannot compare voxel by voxel")
        return 1
    origin = max(abs(v) for v in result["origin_difference_mm"])
    print(f"identical voxels: {100 * result['identical_fraction']:.3f} %   within +-{args.tolerance} grey levels: "
          f"{100 * result['within_tolerance_fraction']:.3f} %   (non-empty voxels: "
          f"{100 * result['nonempty_identical_fraction']:.3f} % / {100 * result['nonempty_within_tolerance_fraction']:.3f} %; "
          f"max |diff| {result['max_abs_difference']}; origin offset {origin:.4f} mm)")
    return 0


def default_plus_data_dir() -> Path:
    """``$SONOGRAPHER_SHARED_DATA/plus``, else ``../shared/data/plus`` beside the repository."""
    env = os.environ.get("SONOGRAPHER_SHARED_DATA")
    if env:
        return Path(env) / "plus"
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "plus"


PLUS_TESTS = {
    "LN_MAXI": ("PlusDeviceSet_VolumeReconstructionOnly_SpinePhantom_LN_MAXI.xml",
                "vtkVolumeReconstructorTestLNMAXIvolumeRef.mha"),
    "NN_MEAN": ("PlusDeviceSet_VolumeReconstructionOnly_SpinePhantom_NN_MEAN.xml",
                "vtkVolumeReconstructorTestNNMEANvolumeRef.mha"),
}


def run_bench_command(args) -> int:
    """Handler of ``sonographer bench compound``."""
    from sonographer.errors import SonographerError
    from sonographer.reporting import check_output_path, write_json_report
    from sonographer.tracked.compounding import compound
    from sonographer.tracked.plus_config import config_from_plus
    from sonographer.tracked.sequence import read_sequence
    from sonographer.tracked.volume import compare_volumes, read_volume

    if args.report:
        check_output_path(args.report)
    folder = Path(args.data) if args.data else default_plus_data_dir()
    sweep = folder / "SpinePhantomFreehand.igs.mha"
    if not sweep.is_file():
        raise SonographerError(f"PLUS test data not found at {folder} (SpinePhantomFreehand.igs.mha); pass --data DIR")
    if args.repeats < 1:
        raise SonographerError(f"--repeats must be >= 1, got {args.repeats}")
    results = {}
    for name in args.configs:
        if name not in PLUS_TESTS:
            raise SonographerError(f"unknown config {name!r}; use {', '.join(PLUS_TESTS)}")
        config_name, reference_name = PLUS_TESTS[name]
        start = time.perf_counter()
        seq = read_sequence(sweep, config=folder / config_name)
        read_s = time.perf_counter() - start
        config = config_from_plus(folder / config_name)
        times, paste, cpu = [], [], []
        volume = None
        for _ in range(args.repeats):
            volume = compound(seq, config)
            times.append(volume.metadata["compound_s"])
            paste.append(volume.metadata["paste_s"])
            cpu.append(volume.metadata["compound_cpu_s"])
        agreement = compare_volumes(volume, read_volume(folder / reference_name))
        results[name] = {
            "frames": len(seq), "grid_size": volume.metadata["grid_size"], "read_s": read_s,
            "compound_s_runs": times, "compound_s_median": statistics.median(times), "compound_s_min": min(times),
            "paste_s_median": statistics.median(paste), "compound_cpu_s_median": statistics.median(cpu),
            "frames_per_s": len(seq) / statistics.median(times),
            "frames_per_cpu_s": len(seq) / statistics.median(cpu),   # the figure that a loaded machine skews less
            "holes_filled": volume.metadata["holes_filled"],
            "identical_fraction_vs_plus": agreement.get("identical_fraction"),
            "within_2_fraction_vs_plus": agreement.get("within_tolerance_fraction"),
        }
        r = results[name]
        print(f"{name}: {r['frames']} frames -> {r['grid_size']} voxels: {r['frames_per_s']:.1f} frames/s ({r['frames_per_cpu_s']:.1f} per CPU s), "
              f"compound median {r['compound_s_median']:.3f} s "
              f"(min {r['compound_s_min']:.3f} s, CPU {r['compound_cpu_s_median']:.3f} s, paste {r['paste_s_median']:.3f} s, "
              f"read {read_s:.3f} s); "
              f"vs PLUS: {100 * (r['identical_fraction_vs_plus'] or 0):.3f} % identical, "
              f"{100 * (r['within_2_fraction_vs_plus'] or 0):.3f} % within +-2")
    load = _load_avg()
    print(f"load average (1, 5, 15 min): {load}  cpus: {os.cpu_count()}")
    if args.report:
        write_json_report(args.report, {"command": "bench compound", "data": str(folder), "repeats": args.repeats,
                                        "results": results, "load_average": load, "cpu_count": os.cpu_count()})
    return 0


__all__ = ["register", "register_bench", "build_config", "default_plus_data_dir", "PLUS_TESTS"]
