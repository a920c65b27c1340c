"""``sonographer train``: learn a reward network (PTR, GPSR, MI-GPSR) from demonstrations.

Examples::

    sonographer train --method mi-gpsr --demos runs/demos/vessel_seen --out runs/mi_gpsr_vessel.pt
    sonographer train --method gpsr --demos runs/demos/vessel_seen --pretrain-demos runs/demos/*_seen \\
        --out runs/gpsr_vessel.pt --report train.json

The demonstrations are cleaned first (final-pose test per phantom, eqs. 11-12; rejections are printed and
reported), optionally ``--select N`` of them are drawn per phantom (the paper uses 6 of 10), and
``--validation`` of them per phantom are held out for validation (or ``--val-demos`` names them).
An interrupted run resumes from ``--out``.
"""

from __future__ import annotations

from sonographer.cli import _args


def register(subparsers) -> None:
    """Adds ``sonographer train``."""
    p = subparsers.add_parser("train", help="train a reward network from demonstrations",
                              description="Train PTR, GPSR or MI-GPSR on demonstration folders; seeded, validated "
                                          "on held-out demonstrations, resumable, atomic checkpoints.")
    p.add_argument("--method", choices=["ptr", "gpsr", "mi-gpsr"], default="mi-gpsr")
    p.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="demonstration folders or files")
    p.add_argument("--val-demos", nargs="+", default=None, metavar="DIR",
                   help="validation demonstrations (default: hold out --validation per phantom from --demos)")
    p.add_argument("--validation", type=_args.non_negative_int, default=1, help="held-out demonstrations per phantom (default 1)")
    p.add_argument("--select", type=_args.non_negative_int, default=0,
                   help="use N randomly chosen (seeded) clean demonstrations per phantom (0: all; paper: 6)")
    p.add_argument("--out", required=True, help="checkpoint to write (resumed when it holds an unfinished run)")
    p.add_argument("--pretrain-demos", nargs="+", default=None, metavar="DIR",
                   help="GPSR: demonstrations whose images pre-train the VAE (default: the training ones)")
    p.add_argument("--steps", type=_args.IntRange(1, 10**7, "a step count"), default=None, help="optimizer steps (default 2500)")
    p.add_argument("--pretrain-steps", type=_args.IntRange(0, 10**7, "a step count"), default=None, help="GPSR VAE pre-training steps (default 1500)")
    p.add_argument("--batch-pairs", type=_args.IntRange(1, 4096, "a batch size"), default=None, help="image pairs per step (default 16)")
    p.add_argument("--lr", type=_args.learning_rate, default=None, help="learning rate in (0, 1] (default 5e-4)")
    p.add_argument("--mine-extra", type=_args.IntRange(0, 4096, "an image count"), default=None,
                   help="MI-GPSR: extra unpaired images whose codes join each MINE batch (default 0)")
    p.add_argument("--mine-steps", type=_args.IntRange(1, 100, "a step count"), default=None, help="MI-GPSR: MINE updates per model step (default 1)")
    p.add_argument("--image-size", type=_args.IntRange(8, 512, "an image side in pixels"), nargs=2, default=None, metavar=("H", "W"),
                   help="network input size, pixels (default 64 64)")
    p.add_argument("--channels", type=_args.IntRange(1, 512, "a channel count"), nargs="+", default=None, help="encoder widths (default 16 32 64 64)")
    p.add_argument("--latent", type=_args.IntRange(1, 1024, "a latent size"), default=None, help="latent size (default 32)")
    p.add_argument("--pool-rows", action="store_true", help="depth-invariant task encoder (max over rows)")
    p.add_argument("--normalization", choices=["unit", "standardize"], default=None,
                   help="image normalization (default unit)")
    p.add_argument("--no-augment", action="store_true", help="train without augmentation")
    p.add_argument("--augment-gain", type=_args.probability, default=None, metavar="P",
                   help="also change the display gain by -24..+6 dB with probability P (not in the paper; "
                        "covers the unseen phantoms' 48 dB against 66 dB; default 0)")
    p.add_argument("--augment-contact-loss", type=_args.probability, default=None, metavar="P",
                   help="also blacken a band of 5-55%% of the columns at one image edge with probability P, as "
                        "partial contact loss shows (not in the paper; default 0)")
    p.add_argument("--focus-phantom", default=None, metavar="NAME",
                   help="with several phantoms: draw --focus-fraction of every batch's pairs from this "
                        "phantom's demonstrations alone (e.g. the seen phantom beside randomized ones)")
    p.add_argument("--focus-fraction", type=_args.FiniteFloat(0.0, 1.0, low_open=True), default=None, metavar="F",
                   help="fraction of each batch's pairs drawn within --focus-phantom (default 0.5 when it is given)")
    p.add_argument("--label-scale", type=_args.FiniteFloat(0.0), default=None, metavar="D",
                   help="gpsr/mi-gpsr: soft pair labels sigmoid((D1 - D2) / D) instead of the paper's hard ones "
                        "(D units; default 0: hard)")
    p.add_argument("--label-scale-scatter", type=_args.FiniteFloat(0.0), default=None, metavar="F",
                   help="gpsr/mi-gpsr: soft pair labels whose scale is F times the median distance D between "
                        "two training demonstrations' end poses on the same phantom (default 0: off)")
    p.add_argument("--no-clean", action="store_true", help="skip the final-pose cleaning")
    p.add_argument("--significance", type=_args.significance, default=0.05, help="cleaning significance level (default 0.05)")
    p.add_argument("--seed", type=_args.seed, default=0)
    p.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    p.add_argument("--overwrite", action="store_true", help="replace a finished checkpoint at --out")
    p.add_argument("--report", default=None, help="write the JSON report here")
    p.set_defaults(func=run_train)


def clean_by_phantom(demos, significance: float):
    """Cleans each phantom's demonstrations separately; returns (kept demos, report rows)."""
    import numpy as np

    from sonographer.demos.cleaning import clean_demonstrations

    kept, rows = [], []
    for phantom in sorted({d.phantom for d in demos}):
        group = [d for d in demos if d.phantom == phantom]
        if len(group) < 3:
            kept += group
            rows.append({"phantom": phantom, "tested": False, "reason": "fewer than 3 demonstrations"})
            continue
        result = clean_demonstrations(np.stack([d.X_RefI[-1] for d in group]), significance)
        kept += [d for d, k in zip(group, result.kept) if k]
        rows.append({"phantom": phantom, "tested": True, **result.to_dict(),
                     "rejected_names": [group[k].name for k in result.rejected]})
    return kept, rows


def training_bytes(network, config) -> float:
    """Rough peak memory of one training step, bytes: the 2 B images of a batch and, per encoder layer, its
    float32 activations kept for the backward pass, counted twice (gradients) for each of the two encoders."""
    H, W = network.image_size
    images = 2 * config.batch_pairs + config.mine_extra
    per_image = 4.0 * H * W * 2
    for layer, channels in enumerate(network.channels, start=1):
        per_image += 4.0 * channels * (H / 2**layer) * (W / 2**layer) * 2 * 2
    return images * per_image


def run_train(args) -> int:
    import torch

    torch.set_num_threads(1)
    import numpy as np

    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.networks import NetworkConfig
    from sonographer.models.train import TrainConfig, split_demonstrations, train_reward
    from sonographer.reporting import check_distinct_inputs, check_output_path, write_json_report

    check_distinct_inputs(args.demos, "--demos")
    check_distinct_inputs([*args.demos, *(args.val_demos or [])], "--demos and --val-demos")
    if args.pretrain_demos:
        check_distinct_inputs(args.pretrain_demos, "--pretrain-demos")
    inputs = [*args.demos, *(args.val_demos or []), *(args.pretrain_demos or [])]
    check_output_path(args.out, inputs, suffixes=(".pt",), flag="--out")
    if args.report:
        check_output_path(args.report, inputs + [args.out], suffixes=(".json",), flag="--report")
    network_kwargs = {}
    if args.image_size:
        network_kwargs["image_size"] = tuple(args.image_size)
    if args.channels:
        network_kwargs["channels"] = tuple(args.channels)
    if args.latent:
        network_kwargs["latent_dim"] = args.latent
    if args.pool_rows:
        network_kwargs["pool_rows"] = True
    if args.normalization:
        network_kwargs["normalization"] = args.normalization
    network = NetworkConfig(**network_kwargs)
    train_kwargs = {"method": args.method, "seed": args.seed, "device": args.device, "augment": not args.no_augment}
    if args.augment_gain is not None:
        train_kwargs["augment_gain_p"] = args.augment_gain
    if args.augment_contact_loss is not None:
        train_kwargs["augment_contact_loss_p"] = args.augment_contact_loss
    for name in ("steps", "pretrain_steps", "batch_pairs", "lr", "mine_extra", "mine_steps", "label_scale",
                 "label_scale_scatter"):
        if getattr(args, name) is not None:
            train_kwargs[name] = getattr(args, name)
    if args.focus_phantom is not None:
        train_kwargs["focus_phantom"] = args.focus_phantom
        train_kwargs["focus_fraction"] = 0.5 if args.focus_fraction is None else args.focus_fraction
    elif args.focus_fraction is not None:
        from sonographer.errors import ConfigError

        raise ConfigError("--focus-fraction needs --focus-phantom NAME (the phantom to draw those pairs from)")
    config = TrainConfig(**train_kwargs)
    _args.check_memory(training_bytes(network, config), f"training {network.image_size[0]} x {network.image_size[1]} "
                       f"inputs with channels {list(network.channels)} and {config.batch_pairs} pairs per step")

    demos = load_demonstrations(args.demos)
    cleaning = []
    if not args.no_clean:
        demos, cleaning = clean_by_phantom(demos, args.significance)
        for row in cleaning:
            if row.get("rejected_names"):
                print(f"cleaning {row['phantom']}: rejected {', '.join(row['rejected_names'])}")
    rng = np.random.default_rng(args.seed)
    train, val = [], []
    for phantom in sorted({d.phantom for d in demos}):
        group = [d for d in demos if d.phantom == phantom]
        if args.select:
            if args.select > len(group):
                from sonographer.errors import DataError

                raise DataError(f"--select {args.select} but only {len(group)} clean demonstrations of {phantom}")
            group = [group[i] for i in sorted(rng.choice(len(group), args.select, replace=False))]
        if args.val_demos is None:
            t, v = split_demonstrations(group, min(args.validation, len(group) - 1), seed=args.seed)
            train += t
            val += v
        else:
            train += group
    if args.val_demos is not None:
        val = load_demonstrations(args.val_demos)
    pretrain = load_demonstrations(args.pretrain_demos) if args.pretrain_demos else None
    print(f"training {config.method} on {len(train)} demonstrations ({', '.join(d.name for d in train)}); "
          f"validation on {', '.join(d.name for d in val) or 'none'}")
    result = train_reward(train, val, args.out, network, config, pretrain_demos=pretrain, overwrite=args.overwrite,
                          info={"cleaning": cleaning})
    best = result.checkpoint.info.get("best_validation_spearman")
    if result.checkpoint.info.get("label_scale"):
        print(f"soft pair labels, scale {result.checkpoint.info['label_scale']:.4g} (D units)")
    print(f"wrote {result.path} after {result.checkpoint.info['steps_done']} steps in {result.seconds:.0f} s"
          + (f"; best validation Spearman {best:.3f}" if best is not None else ""))
    if args.report:
        write_json_report(args.report, {"out": str(result.path), "method": config.method,
                                        "network": network.to_dict(), "train": config.to_dict(),
                                        "train_demonstrations": [d.name for d in train],
                                        "validation_demonstrations": [d.name for d in val],
                                        "cleaning": cleaning, "label_scale": result.checkpoint.info.get("label_scale"),
                                        "history": result.history, "seconds": result.seconds,
                                        "best_validation_spearman": best})
    return 0
