"""Analyses of a reward model under ``sonographer reward``: what its scores depend on, and summaries of its
evaluation reports.

Examples::

    sonographer reward end-frames --model CKPT --demos runs/demos/kidney_unseen --tissue sinus --report end.json
    sonographer reward row-shifts --model CKPT --demos runs/demos/kidney_unseen --report shifts.json
    sonographer reward contact-loss --model CKPT --demos runs/demos/vessel_unseen --report bands.json
    sonographer reward contact-split --evaluation eval.json --demos runs/demos/vessel_unseen --report split.json
    sonographer reward frames --demo runs/demos/vessel_seen/vessel_seen_01.igs.mha --times 0 3 -1 --out row.png
    sonographer reward tissue-figure --end-frames unseen=end.json --out sinus.png --report sinus.json
    sonographer reward paired --set a=old.a.json,new.a.json --set b=old.b.json,new.b.json --report paired.json
    sonographer reward targets --set vessel:seen=seen.json --set vessel:unseen=unseen.json --report targets.json
    sonographer reward table seen=eval.seen.json unseen=eval.unseen.json --markdown table.md --report table.json

:func:`register` is called by :mod:`sonographer.cli.reward` with its sub-command parsers; handlers import
torch and the simulator lazily.
"""

from __future__ import annotations

import argparse


def register(sub) -> None:
    """Adds the analysis actions to the ``sonographer reward`` sub-command parsers ``sub``."""
    end = sub.add_parser("end-frames", help="score re-planned end poses beside the recorded last frames",
                         description="Re-plan every demonstration of a 'demos record' folder from its seed and "
                                     "score the recorded last frame, the simulator's image at the planned end "
                                     "pose, at the standard pose and at the recorded pose (moved along the beam, "
                                     "with other speckle): where a low last-frame reward comes from.")
    end.add_argument("--model", required=True, help="reward checkpoint (.pt)")
    end.add_argument("--demos", required=True, help="a folder written by 'sonographer demos record'")
    end.add_argument("--along-beam-mm", type=float, nargs="+", default=[-0.5, 0.5, 1.0], metavar="MM",
                     help="offsets of the recorded last pose along its beam axis, mm (positive: deeper; "
                          "default -0.5 0.5 1)")
    end.add_argument("--across-plane-mm", type=float, nargs="+", default=[], metavar="MM",
                     help="also score the standard pose moved out of its plane (along y_I) by each offset, mm")
    end.add_argument("--speckle-seeds", type=int, default=0, metavar="N",
                     help="also score the recorded last pose with N other scatterer realizations (default 0)")
    end.add_argument("--tissue", metavar="NAME", help="also report each image's share of this tissue (e.g. sinus)")
    end.add_argument("--report", default=None, help="write the JSON report here")
    end.set_defaults(func=run_end_frames)

    shifts = sub.add_parser("row-shifts", help="last-frame rewards with the image shifted by whole rows",
                            description="Score each demonstration's last frame shifted up (positive) or down by "
                                        "whole rows (edge rows repeated): how much the reward depends on the "
                                        "image's exact depth.")
    shifts.add_argument("--model", required=True, help="reward checkpoint (.pt)")
    shifts.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="demonstration folders or files")
    shifts.add_argument("--shifts", nargs="+", type=int, default=[-4, -3, -2, -1, 0, 1, 2, 3, 4], metavar="ROWS",
                        help="row shifts to score (positive: content moved up; default -4..4)")
    shifts.add_argument("--report", default=None, help="write the JSON report here")
    shifts.set_defaults(func=run_row_shifts)

    bands = sub.add_parser("contact-loss", help="last-frame rewards with a black band at one edge",
                           description="Score each demonstration's last frame with a black band of each width "
                                       "(fraction of the columns) at the left edge and at the right edge, as when "
                                       "one end of the probe face lifts off; the two are averaged.")
    bands.add_argument("--model", required=True, help="reward checkpoint (.pt)")
    bands.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="demonstration folders or files")
    bands.add_argument("--widths", nargs="+", type=float, default=[0.0, 0.1, 0.2, 0.3, 0.4, 0.5], metavar="F",
                       help="band widths, fractions of the columns in [0, 1) (default 0 0.1 ... 0.5)")
    bands.add_argument("--report", default=None, help="write the JSON report here")
    bands.set_defaults(func=run_contact_loss)

    split = sub.add_parser("contact-split", help="an evaluation's Spearman without the frames with contact loss",
                           description="Read a 'reward evaluate' report and the demonstrations it scored, and "
                                       "recompute each demonstration's Spearman on the frames with at most N "
                                       "black columns (columns without contact).")
    split.add_argument("--evaluation", required=True, metavar="EVAL.json",
                       help="a 'sonographer reward evaluate' report")
    split.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="the demonstrations it evaluated")
    split.add_argument("--max-black-columns", type=int, default=5, metavar="N",
                       help="a frame with more black columns counts as contact loss (default 5)")
    split.add_argument("--report", default=None, help="write the JSON report here")
    split.set_defaults(func=run_contact_split)

    frames = sub.add_parser("frames", help="a row of a demonstration's frames at chosen times, as one PNG",
                            description="Tile the frames nearest the given times, enlarged and captioned with "
                                        "their time and number of black columns.")
    frames.add_argument("--demo", required=True, help="one demonstration (.igs.mha sequence file)")
    frames.add_argument("--times", nargs="+", type=float, required=True, metavar="T",
                        help="seconds from the first frame; negative: frames from the end (-1: the last)")
    frames.add_argument("--scale", type=int, default=2, help="enlargement of each tile (default 2)")
    frames.add_argument("--out", required=True, help="PNG to write")
    frames.add_argument("--report", default=None, help="write the JSON report here")
    frames.set_defaults(func=run_frames)

    tissue = sub.add_parser("tissue-figure", help="last-frame reward against a tissue's share of the last frame",
                            description="Draw the reports of 'reward end-frames --tissue NAME': last-frame reward "
                                        "against the tissue's share of the frame, and the standard pose moved out "
                                        "of plane where the reports have it.")
    tissue.add_argument("--end-frames", dest="end_frames", action="append", required=True, metavar="LABEL=REPORT",
                        help="a 'reward end-frames --tissue NAME' report and its legend label (repeat)")
    tissue.add_argument("--out", required=True, help="figure to write (.png/.pdf/.svg)")
    tissue.add_argument("--report", default=None, help="write the JSON report here")
    tissue.set_defaults(func=run_tissue_figure)

    paired = sub.add_parser("paired", help="paired differences of two models' evaluation reports, per set and pooled",
                            description="Pair two models' 'reward evaluate' reports set by set (second minus first) "
                                        "and pooled over the sets (names prefixed by the set's label).")
    paired.add_argument("--set", dest="sets", action="append", required=True, metavar="LABEL=FIRST,SECOND",
                        help="a set's label and the two models' reports on it (repeat)")
    paired.add_argument("--names", nargs=2, default=("first", "second"), metavar=("FIRST", "SECOND"),
                        help="the two models' names in the output (default first second)")
    paired.add_argument("--report", default=None, help="write the JSON report here")
    paired.set_defaults(func=run_paired)

    targets = sub.add_parser("targets", help="check evaluation reports against the reward targets",
                             description="Mean Spearman and calibrated last-frame reward of each set (reports joined "
                                         "by commas are pooled by demonstration count) against the targets of its "
                                         "kind: seen (unseen demonstrations of a seen phantom) or unseen (an unseen "
                                         "phantom).")
    targets.add_argument("--set", dest="sets", action="append", required=True,
                         metavar="ANATOMY:KIND=REPORT[,REPORT...]",
                         help="one evaluated set (repeat); KIND seen or unseen")
    targets.add_argument("--seen-targets", nargs=2, type=float, default=None, metavar=("SPEARMAN", "LAST"),
                         help="targets of the seen sets (default 0.9 0.9)")
    targets.add_argument("--unseen-targets", nargs=2, type=float, default=None, metavar=("SPEARMAN", "LAST"),
                         help="targets of the unseen sets (default 0.8 0.9)")
    targets.add_argument("--report", default=None, help="write the JSON report here")
    targets.set_defaults(func=run_targets)

    table = sub.add_parser("table", help="one table of several evaluation reports (markdown and JSON)",
                           description="One row per 'reward evaluate' report: model, demonstrations, Spearman, "
                                       "last-frame reward (mean and minimum) and the raw last frame of a "
                                       "calibrated model.")
    table.add_argument("reports", nargs="+", metavar="[LABEL=]REPORT",
                       help="evaluation reports, each optionally labelled (default label: the file name without .json)")
    table.add_argument("--markdown", default=None, metavar="MD", help="also write the markdown table here")
    table.add_argument("--report", default=None, help="write the JSON report here")
    table.set_defaults(func=run_table)


def _threads() -> None:
    import torch

    torch.set_num_threads(1)


def _check_outputs(inputs: list, *outputs: str | None) -> None:
    """Refuses outputs that are inputs or each other (sonographer.reporting.check_output_path)."""
    from sonographer.reporting import check_output_path

    written = []
    for out in outputs:
        if out:
            check_output_path(out, [*inputs, *written])
            written.append(out)


def run_end_frames(args: argparse.Namespace) -> int:
    from sonographer.models.end_frames import EndFrameConfig

    config = EndFrameConfig(args.along_beam_mm, args.across_plane_mm, args.speckle_seeds, args.tissue)
    _check_outputs([args.model, args.demos], args.report)
    _threads()
    from sonographer.models.end_frames import end_frame_scores
    from sonographer.models.scoring import RewardScorer
    from sonographer.reporting import write_json_report

    result = end_frame_scores(RewardScorer.from_checkpoint(args.model), args.demos, config)
    rows, across = result["demonstrations"], result["standard_across_plane"]
    print(f"{'demonstration':24s} {'station last':>12s} {'kinematic end':>14s} {'kinematic standard':>19s}"
          f" {'at recorded':>12s}   along the beam ({', '.join(f'{v:+g}' for v in config.along_beam_mm)} mm)"
          "   plan - standard (x, y, z mm; deg)   last pose - planned (x, y, z mm; deg)"
          + (f"   {args.tissue} share" if args.tissue else ""))
    for row in rows:
        pose = "   " + _offset_text(row["plan_vs_standard_mm"], row["plan_vs_standard_deg"])
        if "station_vs_plan_mm" in row:
            pose += "   " + _offset_text(row["station_vs_plan_mm"], row["station_vs_plan_deg"])
        along = " ".join(f"{v:.3f}" for v in row["along_beam"]["rewards"])
        speckle = ""
        if "other_speckle" in row:
            speckle = f"   other speckle {row['other_speckle']['mean']:.3f} +- {row['other_speckle']['std']:.3f} (sd)"
        share = f"   {row['tissue_fraction']:.4f}" if "tissue_fraction" in row else ""
        print(f"{row['name']:24s} {row['station_last']:12.3f} {row['kinematic_end']:14.3f} "
              f"{row['kinematic_standard']:19.3f} {row['at_recorded']:12.3f}   {along}{pose}{speckle}{share}")
    if across is not None:
        print("standard pose moved out of plane (y_I mm: calibrated / raw): " + " ".join(
            f"{mm:+g}: {r:.3f} / {raw:.3f}" for mm, r, raw in
            zip(across["offsets_mm"], across["rewards"], across["raw_rewards"])))
        if "tissue_fraction" in across:
            print(f"{args.tissue} share out of plane: " + " ".join(
                f"{mm:+g}: {v:.4f}" for mm, v in zip(across["offsets_mm"], across["tissue_fraction"])))
    if args.report:
        write_json_report(args.report, {"model": str(args.model), "demos": str(args.demos), **result})
    return 0


def _offset_text(offset_mm: list[float], angle_deg: float) -> str:
    """``+x.xx, +y.yy, +z.zz; a.aa``: a pose offset (mm) and angle (deg)."""
    return ", ".join(f"{v:+.2f}" for v in offset_mm) + f"; {angle_deg:.2f}"


def _print_folders(title: str, folders: list[dict]) -> None:
    print(title)
    for entry in folders:
        print(f"{entry['demos']:40s} " + " ".join(f"{v:.3f}" for v in entry["mean"]))


def run_row_shifts(args: argparse.Namespace) -> int:
    _check_outputs([args.model, *args.demos], args.report)
    _threads()
    from sonographer.models.last_frame_probes import row_shift_scores
    from sonographer.models.scoring import RewardScorer
    from sonographer.reporting import write_json_report

    scorer = RewardScorer.from_checkpoint(args.model)
    folders = row_shift_scores(scorer.score, args.demos, args.shifts, scorer.image_shape[0])
    _print_folders(f"mean last-frame reward with the image shifted up by {args.shifts} rows", folders)
    if args.report:
        write_json_report(args.report, {"model": str(args.model), "shifts_rows": list(args.shifts), "folders": folders})
    return 0


def run_contact_loss(args: argparse.Namespace) -> int:
    _check_outputs([args.model, *args.demos], args.report)
    _threads()
    from sonographer.models.last_frame_probes import edge_band_scores
    from sonographer.models.scoring import RewardScorer
    from sonographer.reporting import write_json_report

    folders = edge_band_scores(RewardScorer.from_checkpoint(args.model).score, args.demos, args.widths)
    _print_folders(f"mean last-frame reward with a black band of {args.widths} of the columns at one edge "
                   "(left/right mean)", folders)
    if args.report:
        write_json_report(args.report, {"model": str(args.model), "band_widths": list(args.widths), "folders": folders})
    return 0


def run_contact_split(args: argparse.Namespace) -> int:
    from sonographer.errors import SonographerError
    from sonographer.models.contact_split import contact_split
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation_reports import load_evaluation_report
    from sonographer.reporting import write_json_report

    if args.max_black_columns < 0:
        raise SonographerError(f"--max-black-columns must be >= 0, got {args.max_black_columns}")
    _check_outputs([args.evaluation, *args.demos], args.report)
    report = load_evaluation_report(args.evaluation)
    demos = {d.name: d for d in load_demonstrations(args.demos)}
    result = contact_split(report, demos, args.max_black_columns)
    for name, row in [(r["name"], r) for r in result["demonstrations"]] + [("mean", result)]:
        print(f"{name:28s} Spearman {row['spearman']:.3f}, full-contact frames only "
              f"{row['spearman_full_contact']:.3f} ({100 * row['contact_loss_fraction']:.0f} % contact loss)")
    if args.report:
        write_json_report(args.report, {"evaluation": str(args.evaluation), "demos": list(args.demos), **result})
    return 0


def run_frames(args: argparse.Namespace) -> int:
    import cv2

    from sonographer.errors import SonographerError
    from sonographer.models.datasets import load_demonstration
    from sonographer.models.frames_figure import frames_figure, nearest_frames
    from sonographer.reporting import atomic_write_bytes, write_json_report

    if args.scale < 1:
        raise SonographerError(f"--scale must be >= 1, got {args.scale}")
    if not str(args.out).lower().endswith(".png"):
        raise SonographerError(f"--out must be a .png path, got {args.out}")
    _check_outputs([args.demo], args.out, args.report)
    demo = load_demonstration(args.demo)
    indices = nearest_frames(demo.timestamps_s, args.times)
    ok, png = cv2.imencode(".png", frames_figure(demo.frames, demo.timestamps_s, indices, args.scale))
    if not ok:
        raise SonographerError(f"could not encode the figure for {args.out}")
    atomic_write_bytes(args.out, png.tobytes())
    print(f"wrote {args.out}: frames {indices}")
    if args.report:
        from sonographer.models.augment import black_columns

        elapsed = demo.timestamps_s - demo.timestamps_s[0]
        write_json_report(args.report, {"demo": str(args.demo), "out": str(args.out), "frames": [
            {"index": i, "time_s": float(elapsed[i]), "black_columns": int(black_columns(demo.frames[i]))}
            for i in indices]})
    return 0


def run_tissue_figure(args: argparse.Namespace) -> int:
    from sonographer.errors import SonographerError
    from sonographer.models.evaluation_reports import parse_labelled
    from sonographer.models.tissue_figure import draw_tissue_figure, load_end_frames_report, tissue_summary
    from sonographer.reporting import write_json_report

    if not str(args.out).lower().endswith((".png", ".pdf", ".svg")):
        raise SonographerError(f"--out must be a .png, .pdf or .svg path, got {args.out}")
    labelled = [parse_labelled(text) for text in args.end_frames]
    _check_outputs([path for _, path in labelled], args.out, args.report)
    reports = [(label, load_end_frames_report(path)) for label, path in labelled]
    draw_tissue_figure(reports, args.out)
    summary = tissue_summary(reports)
    for label, row in summary.items():
        print(f"{label}: {row['count']} demonstrations, rank correlation of tissue share and last-frame reward "
              f"{row['rank_correlation']:+.2f}, median share {100 * row['median_tissue_fraction']:.2f} %")
    print(f"wrote {args.out}")
    if args.report:
        write_json_report(args.report, {"end_frames": dict(labelled), "out": str(args.out), "labels": summary})
    return 0


def run_paired(args: argparse.Namespace) -> int:
    from sonographer.errors import SonographerError
    from sonographer.models.evaluation_reports import paired_sets, parse_labelled
    from sonographer.reporting import write_json_report

    sets = []
    for text in args.sets:
        label, paths = parse_labelled(text, "LABEL=FIRST,SECOND")
        parts = paths.split(",")
        if len(parts) != 2 or "" in parts:
            raise SonographerError(f"--set must be LABEL=FIRST,SECOND, got {text!r}")
        sets.append((label, parts[0], parts[1]))
    _check_outputs([p for _, a, b in sets for p in (a, b)], args.report)
    result = {"first": args.names[0], "second": args.names[1], "difference": "second minus first", **paired_sets(sets)}
    print(f"{args.names[1]} minus {args.names[0]}, mean +- standard error (second higher / count):")
    for label, summary in [*result["sets"].items(), ("pooled", result["pooled"])]:
        cells = [f"{key} {s['mean_difference']:+.3f} +- {s['sem']:.3f} ({s['second_higher']}/{s['count']})"
                 for key, s in summary.items()]
        print(f"  {label}: " + "; ".join(cells))
    if args.report:
        write_json_report(args.report, result)
    return 0


def run_targets(args: argparse.Namespace) -> int:
    from sonographer.models.evaluation_reports import (DEFAULT_TARGETS, check_targets, parse_target_set,
                                                       targets_markdown)
    from sonographer.reporting import write_json_report

    targets = {kind: dict(goal) for kind, goal in DEFAULT_TARGETS.items()}
    for kind, given in (("seen", args.seen_targets), ("unseen", args.unseen_targets)):
        if given is not None:
            targets[kind] = {"spearman": given[0], "last_frame_reward": given[1]}
    sets = [parse_target_set(text) for text in args.sets]
    _check_outputs([p for _, _, paths in sets for p in paths], args.report)
    result = check_targets(sets, targets)
    print(targets_markdown(result))
    if args.report:
        write_json_report(args.report, result)
    return 0


def run_table(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sonographer.models.evaluation_reports import load_evaluation_report, table_markdown, table_row
    from sonographer.reporting import atomic_write_bytes, write_json_report

    labelled = []
    for text in args.reports:
        label, sep, path = text.partition("=")
        labelled.append((label, path) if sep and label and path else (Path(text).name.removesuffix(".json"), text))
    _check_outputs([path for _, path in labelled], args.markdown, args.report)
    rows = [table_row(label, load_evaluation_report(path)) for label, path in labelled]
    text = table_markdown(rows)
    print(text, end="")
    if args.markdown:
        atomic_write_bytes(args.markdown, text.encode())
    if args.report:
        write_json_report(args.report, {"reports": [path for _, path in labelled], "rows": rows})
    return 0
