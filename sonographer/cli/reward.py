"""``sonographer reward evaluate | compare | calibrate | ensemble`` and the benchmarks ``sonographer bench mine`` /
``sonographer bench reward``.

Examples::

    sonographer reward evaluate --model models/checkpoints/mi_gpsr_vessel.pt --demos runs/demos/vessel_unseen \\
        --report eval.json --plot eval.png
    sonographer reward compare --models old.pt new.pt --demos runs/demos_station/vessel_unseen
    sonographer reward ensemble --models s0.pt s1.pt s2.pt --out ens.pt
    sonographer reward calibrate --model ens.pt --demos runs/demos_station/heart_seen --out ens.cal.pt
    sonographer bench mine --report bench_mine.json
    sonographer bench reward --model models/checkpoints/mi_gpsr_vessel.pt --report bench_reward.json
"""

from __future__ import annotations

import sys


def register(subparsers) -> None:
    """Adds ``sonographer reward evaluate``, ``calibrate`` and ``ensemble``."""
    from sonographer.cli import _args

    parser = subparsers.add_parser("reward", help="evaluate a trained reward network on demonstrations")
    sub = parser.add_subparsers(dest="reward_command", metavar="ACTION")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
    ev = sub.add_parser("evaluate", help="reward curves vs 1 - D, Spearman and last-frame reward per demonstration",
                        description="Score every demonstration's frames and compare with the reference 1 - D "
                                    "(D: generalized global distance to the demonstration's end pose).")
    ev.add_argument("--model", required=True, help="reward checkpoint (.pt)")
    _add_scoring_options(ev)
    ev.add_argument("--plot", default=None, help="write a Fig. 10-like figure here (.png/.pdf/.svg)")
    ev.set_defaults(func=run_evaluate)
    cmp = sub.add_parser("compare", help="paired differences of two reward checkpoints on the same demonstrations",
                         description="Evaluate two checkpoints as 'evaluate' does and report, demonstration by "
                                     "demonstration, the second's Spearman and last-frame reward minus the "
                                     "first's, with the mean difference and its standard error per phantom.")
    cmp.add_argument("--models", nargs=2, required=True, metavar=("FIRST", "SECOND"), help="two reward checkpoints")
    _add_scoring_options(cmp)
    cmp.set_defaults(func=run_compare)
    cal = sub.add_parser("calibrate", help="fit the monotonic reward calibration on the training demonstrations",
                         description="Map the network's raw reward so that the training demonstrations' frames "
                                     "nearest their end poses score 1 and the farthest 0 (clipped); rankings do "
                                     "not change. Writes a new checkpoint.")
    cal.add_argument("--model", required=True, help="reward checkpoint (.pt)")
    cal.add_argument("--demos", nargs="+", required=True, metavar="DIR",
                     help="demonstration folders; only the checkpoint's training demonstrations among them are used")
    cal.add_argument("--out", required=True, help="the calibrated checkpoint to write (not --model)")
    cal.add_argument("--fraction", type=_args.FiniteFloat(0.0, 0.5, low_open=True), default=0.1,
                     help="fraction of nearest / farthest frames whose median raw reward maps to 1 / 0 (default 0.1)")
    cal.add_argument("--report", default=None, help="write the JSON report here")
    cal.set_defaults(func=run_calibrate)
    ens = sub.add_parser("ensemble", help="combine checkpoints of one method and architecture into a seed ensemble",
                         description="Write one checkpoint whose reward is the mean of the members' raw rewards "
                                     "(e.g. the same training run with --seed 0, 1, 2); a member that is an "
                                     "ensemble contributes each of its networks (grow an ensemble by more seeds). "
                                     "The ensemble has no calibration: run 'sonographer reward calibrate' on it.")
    ens.add_argument("--models", nargs="+", required=True, metavar="CKPT",
                     help="reward checkpoints with two or more networks in all (one ensemble alone with --shift-rows)")
    ens.add_argument("--out", required=True, help="the ensemble checkpoint to write (not one of --models)")
    ens.add_argument("--shift-rows", nargs="+", type=int, default=None, metavar="ROWS",
                     help="one whole number per network: network k scores the image shifted up by ROWS (down when "
                          "negative), a test-time average over small depth shifts at the same cost, e.g. -2 -1 0 1 2 "
                          "for five networks; an ensemble given alone is re-made with these shifts")
    ens.add_argument("--report", default=None, help="write the JSON report here")
    ens.set_defaults(func=run_ensemble)
    from sonographer.cli import _reward_analysis  # end-frames, row-shifts, contact-loss, paired, targets, ...

    _reward_analysis.register(sub)


def _add_scoring_options(parser) -> None:
    """The options that ``evaluate`` and ``compare`` share: --demos, --frames, --own-distance, --report."""
    parser.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="demonstration folders or files")
    from sonographer.cli import _args

    parser.add_argument("--frames", type=_args.non_negative_int, default=100,
                        help="evenly spread frames per demonstration to score (0: all; default 100)")
    parser.add_argument("--own-distance", action="store_true",
                        help="normalize D on the evaluated demonstrations instead of the checkpoint's training set")
    parser.add_argument("--report", default=None, help="write the JSON report here")


def register_bench(bench_subparsers) -> None:
    """Adds ``sonographer bench mine`` and ``sonographer bench reward``."""
    from sonographer.cli import _args

    mine = bench_subparsers.add_parser("mine", help="MINE vs the closed-form MI of correlated Gaussians",
                                       description="MINE estimates of I(X; Y) for d = 1 and 20 and rho in "
                                                   "{0, 0.5, 0.9} against -(d/2) log(1 - rho^2).")
    mine.add_argument("--dims", type=_args.IntRange(1, 1024, "a dimension"), nargs="+", default=[1, 20])
    mine.add_argument("--rhos", type=_args.FiniteFloat(-1.0, 1.0, low_open=True, high_open=True), nargs="+",
                      default=[0.0, 0.5, 0.9], help="correlations in (-1, 1)")
    mine.add_argument("--steps", type=_args.IntRange(1, 10**7, "a step count"), default=None,
                      help="training steps per case (default: 3000)")
    mine.add_argument("--seed", type=_args.seed, default=0)
    mine.add_argument("--report", default=None, help="write the JSON report here")
    mine.set_defaults(func=run_bench_mine)
    reward = bench_subparsers.add_parser("reward", help="batched reward scoring time per image",
                                         description="Time RewardScorer.score on batches of random images.")
    reward.add_argument("--model", default=None, help="checkpoint (default: the shipped vessel checkpoint)")
    reward.add_argument("--batch", type=_args.IntRange(1, 4096, "a batch size"), default=256,
                        help="images per call (default 256)")
    reward.add_argument("--repeats", type=_args.IntRange(1, 1000, "a count"), default=5,
                        help="timed calls (default 5; the median is reported)")
    reward.add_argument("--report", default=None, help="write the JSON report here")
    reward.set_defaults(func=run_bench_reward)


def _threads() -> None:
    import torch

    torch.set_num_threads(1)


def run_evaluate(args) -> int:
    _threads()
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation import evaluate_demonstrations, plot_reward_curves
    from sonographer.reporting import check_distinct_inputs, check_output_path, write_json_report

    check_distinct_inputs(args.demos, "--demos")
    inputs = [args.model, *args.demos]
    for flag, out, suffixes in (("--report", args.report, (".json",)), ("--plot", args.plot, (".png", ".pdf", ".svg"))):
        if out:
            check_output_path(out, inputs, suffixes=suffixes, flag=flag)
    if args.report and args.plot:
        check_output_path(args.plot, [args.report], flag="--plot")
    demos = load_demonstrations(args.demos)
    scorer, distance, evaluation = _evaluate_model(args.model, demos, args.own_distance, args.frames)
    report = {"model": str(args.model), "method": scorer.method, **_scoring_record(scorer),
              "demos": [str(d) for d in args.demos], "calibrated": scorer.calibration is not None,
              "spearman": evaluation["spearman"], "spearman_sem": evaluation["spearman_sem"],
              "last_frame_reward": evaluation["last_frame_reward"],
              "last_frame_reward_sem": evaluation["last_frame_reward_sem"],
              "per_phantom": evaluation["per_phantom"], "demonstrations": evaluation["demonstrations"]}
    if scorer.calibration is not None:
        raw = evaluate_demonstrations(scorer.raw_score, demos, distance, args.frames or None)
        report["raw"] = {"spearman": raw["spearman"], "last_frame_reward": raw["last_frame_reward"],
                         "per_phantom": raw["per_phantom"],
                         "last_frame_reward_per_demonstration": {r["name"]: r["last_frame_reward"]
                                                                 for r in raw["demonstrations"]}}
    print(f"{'demonstration':28s} {'phantom':16s} {'Spearman':>9s} {'last frame':>11s}")
    for r in evaluation["demonstrations"]:
        print(f"{r['name']:28s} {r['phantom']:16s} {r['spearman']:9.3f} {r['last_frame_reward']:11.3f}")
    for phantom, row in evaluation["per_phantom"].items():
        spread = (f"standard errors {row['spearman_sem']:.3f}, {row['last_frame_reward_sem']:.3f}; "
                  f"{row['count']} demonstrations" if row["count"] >= 2 else "1 demonstration: no standard error")
        print(f"{'mean':28s} {phantom:16s} {row['spearman']:9.3f} {row['last_frame_reward']:11.3f}   ({spread})")
    if args.plot:
        plot_reward_curves(evaluation, args.plot, title=f"{scorer.method}: {args.model}")
    if args.report:
        write_json_report(args.report, report)
    return 0


def _evaluate_model(model, demos, own_distance: bool, frames: int):
    """(scorer, distance, evaluation) of one checkpoint on loaded demonstrations, D normalized as in its
    training unless ``own_distance``."""
    from sonographer.models.evaluation import evaluate_demonstrations
    from sonographer.models.ranking import GlobalDistance
    from sonographer.models.scoring import RewardScorer

    scorer = RewardScorer.from_checkpoint(model)
    distance = None
    if not own_distance and scorer.checkpoint.distance:
        distance = GlobalDistance.from_dict(scorer.checkpoint.distance)
    return scorer, distance, evaluate_demonstrations(scorer.score, demos, distance, frames or None)


def run_compare(args) -> int:
    _threads()
    from sonographer.errors import SonographerError
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation import paired_differences
    from sonographer.reporting import check_distinct_inputs, check_output_path, write_json_report

    first, second = args.models
    check_distinct_inputs(args.demos, "--demos")
    if args.report:
        check_output_path(args.report, [first, second, *args.demos], suffixes=(".json",), flag="--report")
    if first == second:
        raise SonographerError("--models names the same checkpoint twice; compare two different ones")
    demos = load_demonstrations(args.demos)
    evaluations = [_evaluate_model(m, demos, args.own_distance, args.frames)[2] for m in (first, second)]
    paired = paired_differences(*evaluations)
    print(f"second ({second}) minus first ({first}), per demonstration:")
    print(f"{'demonstration':28s} {'phantom':16s} {'Spearman':>9s} {'last frame':>11s}")
    for r in paired["demonstrations"]:
        print(f"{r['name']:28s} {r['phantom']:16s} {r['spearman'][2]:+9.3f} {r['last_frame_reward'][2]:+11.3f}")
    for phantom, row in [*paired["per_phantom"].items(), ("all", paired["overall"])]:
        s, l = row["spearman"], row["last_frame_reward"]
        print(f"{'mean +- standard error':28s} {phantom:16s} {s['mean_difference']:+.3f} +- {s['sem']:.3f}, "
              f"last frame {l['mean_difference']:+.3f} +- {l['sem']:.3f} (second higher on {s['second_higher']} "
              f"and {l['second_higher']} of {s['count']})")
    if args.report:
        write_json_report(args.report, {"models": [str(first), str(second)], "demos": [str(d) for d in args.demos],
                                        "difference": "second minus first", **paired})
    return 0


def run_calibrate(args) -> int:
    _threads()
    from sonographer.errors import DataError
    from sonographer.models.checkpoint import load_checkpoint, save_checkpoint
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.ranking import GlobalDistance, fit_global_distance, state_differences
    from sonographer.models.scoring import RewardScorer, fit_calibration
    from sonographer.models.train import tilt_prior_or_none
    from sonographer.reporting import check_distinct_inputs, check_output_path, write_json_report

    check_distinct_inputs(args.demos, "--demos")
    check_output_path(args.out, [args.model, *args.demos], suffixes=(".pt",), flag="--out")
    if args.report:
        check_output_path(args.report, [args.model, *args.demos, args.out], suffixes=(".json",), flag="--report")
    checkpoint = load_checkpoint(args.model)
    if checkpoint.training_state is not None:
        raise DataError(f"{args.model} is an unfinished training run; finish it before calibrating")
    demos = load_demonstrations(args.demos)
    names = set(checkpoint.info.get("train_demonstrations", []))
    chosen = [d for d in demos if d.name in names] if names else demos
    if not chosen:
        raise DataError(f"none of the checkpoint's training demonstrations ({', '.join(sorted(names))}) are in "
                        f"{' '.join(args.demos)}")
    distance = (GlobalDistance.from_dict(checkpoint.distance) if checkpoint.distance
                else fit_global_distance([state_differences(d.X_RefI) for d in chosen]))
    scorer = RewardScorer(checkpoint, calibrated=False)
    checkpoint.calibration = fit_calibration(scorer.raw_score, chosen, distance, fraction=args.fraction)
    checkpoint.tilt_prior = tilt_prior_or_none(chosen)
    save_checkpoint(args.out, checkpoint)
    c, tilt = checkpoint.calibration, checkpoint.tilt_prior
    print(f"calibrated on {len(chosen)} demonstrations: raw {c['low']:.3f} -> 0, raw {c['high']:.3f} -> 1; "
          f"wrote {args.out}")
    if tilt is None:
        print("no tilt prior: the demonstrations' poses give none (fewer than two, or not in a z-up frame)")
    else:
        print(f"experts' final tilt rx {tilt['rx_mean_deg']:+.2f} +- {tilt['rx_std_deg']:.2f} deg "
              f"(the acquisition loop's tilt prior)")
    if args.report:
        write_json_report(args.report, {"model": str(args.model), "out": str(args.out), "calibration": c,
                                        "tilt_prior": tilt})
    return 0


def _scoring_record(scorer) -> dict:
    """How a scorer scores, for reports: how many networks it averages and their row shifts (or None)."""
    return {"networks": len(scorer.models), "member_shift_rows": scorer.checkpoint.member_shift_rows}


def run_ensemble(args) -> int:
    from sonographer.models.checkpoint import load_checkpoint, make_ensemble, save_checkpoint
    from sonographer.reporting import check_distinct_inputs, check_output_path, write_json_report

    check_distinct_inputs(args.models, "--models")
    check_output_path(args.out, args.models, suffixes=(".pt",), flag="--out")
    if args.report:
        check_output_path(args.report, [*args.models, args.out], suffixes=(".json",), flag="--report")
    ensemble = make_ensemble([load_checkpoint(path) for path in args.models], args.shift_rows)
    save_checkpoint(args.out, ensemble)
    shifts = f", rows shifted by {ensemble.member_shift_rows}" if ensemble.member_shift_rows else ""
    print(f"ensemble of {ensemble.n_members} {ensemble.method} networks{shifts} "
          f"({len(ensemble.info['train_demonstrations'])} training demonstrations in all); wrote {args.out}")
    if args.report:
        write_json_report(args.report, {"out": str(args.out), "method": ensemble.method,
                                        "members": ensemble.info["members"],
                                        "member_shift_rows": ensemble.member_shift_rows,
                                        "train_demonstrations": ensemble.info["train_demonstrations"]})
    return 0


def run_bench_mine(args) -> int:
    _threads()
    from sonographer.models.mine import run_mine_bench
    from sonographer.reporting import check_output_path, write_json_report

    if args.report:
        check_output_path(args.report, suffixes=(".json",), flag="--report")

    cases = []
    for d in args.dims:
        config = bench_mine_config(d, args.steps)
        cases += run_mine_bench(dims=(d,), rhos=tuple(args.rhos), config=config, seed=args.seed)
    print(f"{'d':>3s} {'rho':>5s} {'true MI':>9s} {'MINE':>9s} {'error':>8s} {'steps':>6s} {'s':>6s}")
    for c in cases:
        err = c["estimate"] - c["true_mi"]
        rel = f"{100 * err / c['true_mi']:+.1f}%" if c["true_mi"] > 0 else f"{err:+.4f}"
        print(f"{c['d']:3d} {c['rho']:5.2f} {c['true_mi']:9.4f} {c['estimate']:9.4f} {rel:>8s} {c['steps']:6d} "
              f"{c['seconds']:6.1f}")
    if args.report:
        write_json_report(args.report, {"cases": cases, "config": {"seed": args.seed}})
    return 0


def bench_mine_config(d: int, steps: int | None = None):
    """The bench's MINE settings: batch 256 in 1-D; batch 1024 in higher dimensions (less bias at large MI)."""
    from sonographer.models.mine import MineBenchConfig

    if d <= 2:
        config = MineBenchConfig(steps=3000, batch=256, hidden=(128, 128))
    else:
        config = MineBenchConfig(steps=3000, batch=1024, hidden=(128, 128))
    if steps is not None:
        config.steps = int(steps)
    return config


def run_bench_reward(args) -> int:
    _threads()
    import time

    import numpy as np

    from sonographer.models.scoring import RewardScorer, default_checkpoint
    from sonographer.reporting import check_output_path, write_json_report

    if args.report:
        check_output_path(args.report, [args.model] if args.model else [], suffixes=(".json",), flag="--report")

    path = args.model or default_checkpoint("vessel")
    scorer = RewardScorer.from_checkpoint(path, batch_size=args.batch)
    rows, cols = scorer.image_shape
    images = np.random.default_rng(0).integers(0, 256, (args.batch, rows, cols), dtype=np.uint8)
    scorer.score(images[:8])  # warm-up
    times = []
    for _ in range(max(1, args.repeats)):
        start = time.perf_counter()
        scorer.score(images)
        times.append(time.perf_counter() - start)
    per_image_ms = 1000.0 * float(np.median(times)) / args.batch
    import torch

    report = {"model": str(path), "method": scorer.method, **_scoring_record(scorer), "image_shape": [rows, cols],
              "network_input": list(scorer.checkpoint.network.image_size), "batch": args.batch,
              "per_image_ms": per_image_ms, "batch_seconds": times, "device": str(scorer.device),
              "torch_threads": torch.get_num_threads()}
    print(f"{scorer.method} {rows}x{cols} -> {scorer.checkpoint.network.image_size}: {per_image_ms:.3f} ms per image "
          f"(batch {args.batch}, median of {len(times)}, {scorer.device})", file=sys.stdout)
    if args.report:
        write_json_report(args.report, report)
    return 0
