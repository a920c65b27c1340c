"""Training PTR, GPSR and MI-GPSR reward networks from demonstrations (seeded, resumable, validated).

- PTR: temporal pairs within each demonstration; loss = VAE(x1) + VAE(x2) + BCE(sigmoid(k (r2 - r1)))
  with the paper's k = 1 (``k_re_ptr``); VAE, FCN trained end to end.
- GPSR: the VAE is first pre-trained (``pretrain_steps``) on images of the pre-training demonstrations
  (by default all training demonstrations given; pass more phantoms' demonstrations for "many
  phantoms"), then frozen; the FCN learns from spatial pairs with BCE on sigmoid(k_re (r2 - r1)), k_re = 10.
- MI-GPSR (Algorithm 1): per step, (1) encode both images with E_r and E_d; (2) one MINE step on the
  detached codes (bias-corrected gradient, ``models/mine.py``); (3) one model step on
  ``w_rec L_rec + w_mi I_hat(Z_r; Z_d) + w_rank L_rank``: L_rec (decoder on [Z_r, Z_d]) reaches E_r, E_d
  and the decoder, the MI estimate reaches E_r and E_d (T is not stepped here), L_rank reaches E_r and
  the FCN -- the same parameter groups as the paper's three gradient lines.  MINE sees the codes of both
  images of the batch (2 B samples).

Divergence: a step whose loss is NaN or infinite stops training with a one-line error, and no checkpoint
with non-finite weights is ever written (the last resumable checkpoint, if any, is kept).  Resuming
refuses other hyperparameters or demonstrations than the interrupted run's, naming each that differs.

Validation: every ``val_every`` steps the model scores the held-out demonstrations; the weights with the
best mean Spearman correlation to 1 - D are the checkpoint's scoring weights.  Checkpoints are written
atomically every ``checkpoint_every`` steps with the full training state, so that an interrupted run
resumes where it stopped (same seed, same result as an uninterrupted run up to the resumed step's RNG).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from sonographer.errors import ConfigError, DataError, SonographerError
from sonographer.models.augment import AugmentConfig
from sonographer.models.checkpoint import Checkpoint, check_compatible, load_checkpoint, save_checkpoint
from sonographer.models.datasets import Demonstration, PairSampler, pool_demonstrations, resize_frames
from sonographer.models.evaluation import evaluate_demonstrations
from sonographer.models.mine import Mine
from sonographer.models.networks import METHODS, NetworkConfig, build_model, preprocess_images
from sonographer.models.ranking import GlobalDistance, end_pose_scatter, ranking_loss, spatial_pair_labels


@dataclass
class TrainConfig:
    """Training settings (saved in the checkpoint).

    Attributes:
        method: "ptr", "gpsr" or "mi-gpsr".
        steps: optimizer steps of the reward learning; batch_pairs: image pairs per step.
        lr: Adam learning rate of the networks; mine_lr: of the MINE statistics network.
        k_re: the ranking coefficient of GPSR and MI-GPSR (10); k_re_ptr: PTR's (1, the paper's sigmoid(r2 - r1)).
        label_scale: GPSR / MI-GPSR: 0 for the paper's hard pair labels; otherwise soft labels
            ``sigmoid((D1 - D2) / label_scale)`` (D units; :func:`~sonographer.models.ranking.spatial_pair_labels`).
        label_scale_scatter: GPSR / MI-GPSR: when positive, ``label_scale`` is this multiple of the training
            demonstrations' end-pose scatter (:func:`~sonographer.models.ranking.end_pose_scatter`, per
            phantom), resolved when training starts and saved in the checkpoint's ``info["label_scale"]``.
        frames_per_demo: each demonstration is downsampled to this many frames (100).
        augment: apply the paper's augmentation to training images.
        augment_gain_p: probability of the display-gain augmentation (:class:`AugmentConfig`, ``gain_p``;
            0 = the paper's seven transformations only).
        augment_contact_loss_p: probability of the partial-contact-loss augmentation (a black band at one
            image edge; :class:`AugmentConfig`, ``contact_loss_p``; 0 = off).
        augment_scale: augmentation runs on frames resized to this multiple of the network input size
            (0: the recorded size; 2 keeps augmentation cheap on a CPU).
        beta_kl: weight of the VAE's KL term (PTR, GPSR pre-training).
        w_rec, w_mi, w_rank: MI-GPSR loss weights.
        mine_hidden: hidden widths of the MINE statistics network.
        mine_extra: MI-GPSR: codes of this many extra (unpaired, augmented) training images join the 2 B
            codes of the pairs in the MINE batch and in the MI penalty, so that I_hat(Z_r; Z_d) is
            estimated on 2 B + mine_extra samples (0: only the pairs' images, the paper's batch).
        mine_steps: MINE updates of T per model step (each on a new shuffle of the same detached codes).
        pretrain_steps, pretrain_batch: GPSR's VAE pre-training.
        focus_phantom, focus_fraction: with several phantoms, this fraction of every batch's pairs is drawn
            from the pairs within the demonstrations of ``focus_phantom`` (both frames on it), the rest
            from all pairs as usual ("" and 0: no focus).  For training on the phantom of interest with
            randomized phantoms beside it, so that they regularize without outnumbering it.
        val_every, checkpoint_every: in steps.
        seed: seeds weights, sampling and augmentation.
        device: "auto" (CUDA when present), "cpu" or "cuda".
    """

    method: str = "mi-gpsr"
    steps: int = 2500
    batch_pairs: int = 16
    lr: float = 5e-4
    mine_lr: float = 2e-4
    k_re: float = 10.0
    k_re_ptr: float = 1.0
    label_scale: float = 0.0
    label_scale_scatter: float = 0.0
    frames_per_demo: int = 100
    augment: bool = True
    augment_scale: int = 2
    augment_gain_p: float = 0.0
    augment_contact_loss_p: float = 0.0
    beta_kl: float = 1.0
    w_rec: float = 1.0
    w_mi: float = 0.5
    w_rank: float = 1.0
    mine_hidden: tuple[int, ...] = (64, 64)
    mine_extra: int = 0
    mine_steps: int = 1
    pretrain_steps: int = 1500
    pretrain_batch: int = 32
    focus_phantom: str = ""
    focus_fraction: float = 0.0
    val_every: int = 250
    checkpoint_every: int = 250
    seed: int = 0
    device: str = "auto"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")
        self.mine_hidden = tuple(int(v) for v in self.mine_hidden)
        for name in ("steps", "batch_pairs", "frames_per_demo", "val_every", "checkpoint_every", "mine_steps"):
            if int(getattr(self, name)) <= 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if int(self.mine_extra) < 0:
            raise ConfigError(f"mine_extra must be at least 0, got {self.mine_extra}")
        if not 0.0 <= float(self.focus_fraction) <= 1.0:
            raise ConfigError(f"focus_fraction is a fraction in [0, 1], got {self.focus_fraction}")
        if bool(self.focus_phantom) != (float(self.focus_fraction) > 0.0):
            raise ConfigError("focus_phantom and focus_fraction go together: name the phantom and give a "
                              f"fraction in (0, 1] (got {self.focus_phantom!r} and {self.focus_fraction})")
        for name in ("label_scale", "label_scale_scatter"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{name} must be a finite number >= 0 (0: off), got {getattr(self, name)}")
        if self.label_scale > 0.0 and self.label_scale_scatter > 0.0:
            raise ConfigError("give label_scale (a distance) or label_scale_scatter (a multiple of the end-pose "
                              "scatter), not both")
        if self.method == "ptr" and (self.label_scale > 0.0 or self.label_scale_scatter > 0.0):
            raise ConfigError("soft pair labels (label_scale, label_scale_scatter) apply to the spatial pairs of "
                              "gpsr and mi-gpsr; ptr's temporal pairs have no distances")
        for name in ("augment_gain_p", "augment_contact_loss_p"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ConfigError(f"{name} is a probability in [0, 1], got {getattr(self, name)}")

    def to_dict(self) -> dict:
        data = asdict(self)
        data["mine_hidden"] = list(self.mine_hidden)
        return data


@dataclass
class TrainResult:
    """What :func:`train_reward` returns."""

    path: Path
    checkpoint: Checkpoint
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device 'cuda' requested but no CUDA GPU is available")
    return torch.device(name)


class _Learner:
    """Holds one method's model, optimizers and step function."""

    def __init__(self, method: str, network: NetworkConfig, config: TrainConfig, device: torch.device):
        self.method, self.config, self.device = method, config, device
        self.model = build_model(method, network).to(device)
        self.mine = Mine(network.latent_dim, network.latent_dim, config.mine_hidden).to(device) \
            if method == "mi-gpsr" else None
        if method == "gpsr":
            params = list(self.model.head.parameters())
        else:
            params = list(self.model.parameters())
        self.optimizer = torch.optim.Adam(params, lr=config.lr)
        self.mine_optimizer = torch.optim.Adam(self.mine.parameters(), lr=config.mine_lr) if self.mine else None
        self.pretrain_optimizer = torch.optim.Adam(self.model.vae.parameters(), lr=config.lr) \
            if method == "gpsr" else None
        self.generator = torch.Generator(device="cpu").manual_seed(config.seed + 7)

    # ------------------------------------------------------------------------------------- state
    def state(self) -> dict:
        out = {"model": copy.deepcopy(self.model.state_dict()), "optimizer": self.optimizer.state_dict(),
               "generator": self.generator.get_state()}
        if self.mine is not None:
            out["mine"] = self.mine.state_dict()
            out["mine_optimizer"] = self.mine_optimizer.state_dict()
        if self.pretrain_optimizer is not None:
            out["pretrain_optimizer"] = self.pretrain_optimizer.state_dict()
        return out

    def load(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        if self.mine is not None:
            self.mine.load_state_dict(state["mine"])
            self.mine_optimizer.load_state_dict(state["mine_optimizer"])
        if self.pretrain_optimizer is not None and "pretrain_optimizer" in state:
            self.pretrain_optimizer.load_state_dict(state["pretrain_optimizer"])

    # -------------------------------------------------------------------------------------- steps
    def pretrain_step(self, x: torch.Tensor) -> dict:
        loss, _, _ = self.model.vae.loss(x.to(self.device), self.config.beta_kl, None)
        self.pretrain_optimizer.zero_grad()
        loss.backward()
        self.pretrain_optimizer.step()
        return {"vae": float(loss.detach())}

    def step(self, x1: torch.Tensor, x2: torch.Tensor, g: torch.Tensor, extra: torch.Tensor | None = None
             ) -> dict:
        """One optimizer step on pairs (x1, x2) with labels g; ``extra`` (M, 1, H, W): MI-GPSR's
        unpaired images whose codes only join the MINE batch (:attr:`TrainConfig.mine_extra`)."""
        c = self.config
        x1, x2, g = x1.to(self.device), x2.to(self.device), g.to(self.device)
        m = self.model
        if self.method == "ptr":
            l1, z1, _ = m.vae.loss(x1, c.beta_kl)
            l2, z2, _ = m.vae.loss(x2, c.beta_kl)
            rank = ranking_loss(m.head(z1), m.head(z2), g, c.k_re_ptr)
            loss = l1 + l2 + rank
            logs = {"vae": float((l1 + l2).detach()), "rank": float(rank.detach())}
        elif self.method == "gpsr":
            rank = ranking_loss(m.reward(x1), m.reward(x2), g, c.k_re)
            loss = rank
            logs = {"rank": float(rank.detach())}
        else:
            zr1, zd1 = m.encode(x1)
            zr2, zd2 = m.encode(x2)
            zr, zd = torch.cat([zr1, zr2]), torch.cat([zd1, zd2])
            if extra is not None and len(extra):
                zr_x, zd_x = m.encode(extra.to(self.device))
                zr, zd = torch.cat([zr, zr_x]), torch.cat([zd, zd_x])
            for _ in range(c.mine_steps):
                mine_loss, mi_batch = self.mine.training_loss(zr.detach(), zd.detach())
                self.mine_optimizer.zero_grad()
                mine_loss.backward()
                self.mine_optimizer.step()
            # MI is never negative: an estimate below 0 is estimator error, not information to remove.
            mi = self.mine.lower_bound(zr, zd).clamp_min(0.0)
            rec = ((m.reconstruct(zr1, zd1) - x1) ** 2).mean() + ((m.reconstruct(zr2, zd2) - x2) ** 2).mean()
            rank = ranking_loss(m.head(zr1), m.head(zr2), g, c.k_re)
            loss = c.w_rec * rec + c.w_mi * mi + c.w_rank * rank
            logs = {"rec": float(rec.detach()), "mi": float(mi_batch), "rank": float(rank.detach())}
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        if self.mine_optimizer is not None:
            self.mine_optimizer.zero_grad()  # T's gradients from the model step are discarded
        return logs


class TrainingDiverged(SonographerError):
    """A training loss or the weights became NaN or infinite (e.g. too large a learning rate)."""


# Settings that may differ between an interrupted run and its resumption (they do not change the result).
RESUMABLE_SETTINGS = ("device",)


def check_finite_logs(logs: dict, step: int, config: TrainConfig, phase: str = "training") -> None:
    """Raises :class:`TrainingDiverged` when a loss of ``logs`` (one step's) is NaN or infinite."""
    bad = {k: v for k, v in logs.items() if not math.isfinite(float(v))}
    if bad:
        shown = ", ".join(f"{k} loss {v}" for k, v in bad.items())
        raise TrainingDiverged(f"{phase} diverged at step {step} ({shown}) with learning rate {config.lr:g}: try a "
                               "smaller --lr; no checkpoint with these weights was written")


def non_finite_tensors(state: dict) -> list[str]:
    """Names of the floating-point tensors of ``state`` (a state dict) that hold NaN or infinite values."""
    return [k for k, v in state.items()
            if isinstance(v, torch.Tensor) and v.is_floating_point() and not bool(torch.isfinite(v).all())]


def changed_settings(previous: Checkpoint, config: TrainConfig, train_names: list[str], val_names: list[str]
                     ) -> list[str]:
    """What differs between an unfinished run ``previous`` and the requested one: each as
    ``"name old -> new"`` (hyperparameters of :class:`TrainConfig` except :data:`RESUMABLE_SETTINGS`, and the
    training and validation demonstrations)."""
    new = config.to_dict()
    changes = [f"{k} {previous.train[k]!r} -> {new[k]!r}" for k in new
               if k in previous.train and k not in RESUMABLE_SETTINGS and previous.train[k] != new[k]]
    for key, names in (("train_demonstrations", train_names), ("validation_demonstrations", val_names)):
        old = previous.info.get(key)
        if old is not None and list(old) != list(names):
            changes.append(f"{key.replace('_', ' ')} {len(old)} -> {len(names)}"
                           + (" (other names)" if len(old) == len(names) else ""))
    return changes


def _scorer(model: torch.nn.Module, network: NetworkConfig, device: torch.device):
    def score(images: np.ndarray) -> np.ndarray:
        model.eval()
        with torch.no_grad():
            out = model.reward(preprocess_images(images, network).to(device)).cpu().numpy()
        model.train()
        return out
    return score


def split_demonstrations(demos: Sequence[Demonstration], validation: int = 1, seed: int = 0
                         ) -> tuple[list[Demonstration], list[Demonstration]]:
    """Seeded split into (training, validation) demonstrations; ``validation`` of them held out."""
    if validation < 0 or validation >= len(demos):
        raise DataError(f"cannot hold out {validation} of {len(demos)} demonstrations for validation")
    order = np.random.default_rng(seed).permutation(len(demos))
    held = set(order[:validation].tolist())
    return ([d for i, d in enumerate(demos) if i not in held], [d for i, d in enumerate(demos) if i in held])


def tilt_prior_or_none(demos: Sequence[Demonstration]) -> dict | None:
    """The demonstrations' final-tilt record (:func:`sonographer.planning.tilt_prior.fit_tilt_prior`), or
    None when they cannot give one (fewer than two, or poses not in a z-up frame): the reward itself does
    not need it, only the acquisition loop's prior."""
    from sonographer.planning.tilt_prior import fit_tilt_prior

    try:
        return fit_tilt_prior(demos)
    except DataError:
        return None


def resolve_label_scale(config: TrainConfig, train_demos: Sequence[Demonstration], distance: GlobalDistance
                        ) -> float:
    """The soft-label scale (D units) that ``config`` asks for: ``label_scale``, or ``label_scale_scatter``
    times the end-pose scatter of ``train_demos`` (grouped by phantom); 0 means hard labels."""
    if config.label_scale_scatter > 0.0:
        scatter = end_pose_scatter([d.X_RefI for d in train_demos], [d.phantom for d in train_demos], distance)
        return float(config.label_scale_scatter * scatter)
    return float(config.label_scale)


def train_reward(train_demos: Sequence[Demonstration], val_demos: Sequence[Demonstration], out: str | Path,
                 network: NetworkConfig = NetworkConfig(), config: TrainConfig = TrainConfig(),
                 pretrain_demos: Sequence[Demonstration] | None = None, overwrite: bool = False,
                 show_progress: bool = True, info: dict | None = None, stop_after: int | None = None
                 ) -> TrainResult:
    """Trains ``config.method`` on ``train_demos``, validates on ``val_demos``, checkpoints to ``out``.

    An existing ``out`` that holds an unfinished training state for the same method and architecture is
    resumed; a finished checkpoint is refused unless ``overwrite``.  ``stop_after``: stop once this many
    steps are done and leave a resumable checkpoint (as an interruption would).
    """
    from tqdm import tqdm

    out = Path(out)
    if not train_demos:
        raise DataError("no training demonstrations")
    image_shape = tuple(train_demos[0].frames.shape[1:])
    for demo in list(train_demos) + list(val_demos):
        if tuple(demo.frames.shape[1:]) != image_shape:
            raise DataError(f"demonstration {demo.name} has {demo.frames.shape[1:]} images, others {image_shape}")
    device = _device(config.device)
    torch.manual_seed(config.seed)
    learner = _Learner(config.method, network, config, device)
    mode = "temporal" if config.method == "ptr" else "spatial"
    focus_demos = [k for k, d in enumerate(train_demos) if d.phantom == config.focus_phantom]
    if config.focus_phantom and not focus_demos:
        raise DataError(f"focus phantom {config.focus_phantom!r} has no training demonstrations; phantoms: "
                        f"{', '.join(sorted({d.phantom for d in train_demos}))}")
    pooled = pool_demonstrations(train_demos, config.frames_per_demo, mode)
    distance: GlobalDistance = pooled.ranking.distance
    label_scale = resolve_label_scale(config, train_demos, distance)
    if label_scale > 0.0:
        pooled.ranking.labels = spatial_pair_labels(pooled.ranking.distances, pooled.ranking.pairs, label_scale)[1]
    augment = (AugmentConfig(gain_p=config.augment_gain_p, contact_loss_p=config.augment_contact_loss_p)
               if config.augment else None)
    sampler = PairSampler(pooled, network, seed=config.seed, augment=augment, augment_scale=config.augment_scale,
                          focus_demos=focus_demos, focus_fraction=config.focus_fraction)
    step, best, history, best_state, elapsed, pretrained = 0, -math.inf, [], None, 0.0, 0

    if out.exists():
        previous = load_checkpoint(out)
        changes = [] if previous.training_state is None else changed_settings(
            previous, config, [d.name for d in train_demos], [d.name for d in val_demos])
        if previous.training_state is None:
            if not overwrite:
                raise SonographerError(f"{out} already holds a finished checkpoint; choose another --out "
                                       "or pass --overwrite")
        elif changes and not overwrite:
            check_compatible(previous, config.method, network, image_shape)
            raise SonographerError(f"{out} holds an unfinished run with other settings ({'; '.join(changes)}); "
                                   "resume it with the same ones, choose another --out, or pass --overwrite to "
                                   "start again")
        elif not changes:
            check_compatible(previous, config.method, network, image_shape)
            ts = previous.training_state
            learner.load(ts["learner"])
            sampler.rng.bit_generator.state = ts["sampler_rng"]
            torch.set_rng_state(ts["torch_rng"])
            step, best, history = int(ts["step"]), float(ts["best"]), list(previous.info.get("history", []))
            pretrained, elapsed = int(ts.get("pretrained", 0)), float(ts.get("seconds", 0.0))
            best_state = previous.model_state if math.isfinite(best) else None

    base_info = {"train_demonstrations": [d.name for d in train_demos],
                 "validation_demonstrations": [d.name for d in val_demos],
                 "phantoms": sorted({d.phantom for d in train_demos}), "pairs": int(len(pooled.ranking.pairs)),
                 "device": str(device), "label_scale": label_scale, **(info or {})}

    tilt_prior = tilt_prior_or_none(train_demos)

    def write(final: bool) -> Checkpoint:
        state = best_state if best_state is not None else learner.model.state_dict()
        bad = non_finite_tensors(state) or non_finite_tensors(learner.model.state_dict())
        if bad:
            raise TrainingDiverged(f"training diverged by step {step}: weights {', '.join(bad[:3])} hold NaN or "
                                   f"infinite values (learning rate {config.lr:g}): try a smaller --lr; {out} was "
                                   "not written")
        ckpt = Checkpoint(method=config.method, network=network, image_shape=image_shape, model_state=state,
                          train=config.to_dict(), distance=distance.to_dict(),
                          info={**base_info, "history": history, "steps_done": step,
                                "best_validation_spearman": best if math.isfinite(best) else None,
                                "seconds": elapsed},
                          training_state=None if final else {
                              "learner": learner.state(), "sampler_rng": sampler.rng.bit_generator.state,
                              "torch_rng": torch.get_rng_state(), "step": step, "best": best,
                              "pretrained": pretrained, "seconds": elapsed},
                          tilt_prior=tilt_prior)
        save_checkpoint(out, ckpt)
        ckpt.path = out
        return ckpt

    def validate() -> None:
        nonlocal best, best_state
        if not val_demos:
            return
        ev = evaluate_demonstrations(_scorer(learner.model, network, device), val_demos, distance,
                                     config.frames_per_demo)
        rho = ev["spearman"] if math.isfinite(ev["spearman"]) else -1.0
        entry = {"step": step, "val_spearman": ev["spearman"], "val_last_frame": ev["last_frame_reward"]}
        # means of the step logs since the last validation (e.g. "mi": the MINE estimate of I(Z_r; Z_d))
        entry.update({f"train_{k}": float(np.mean(v)) for k, v in window.items()})
        window.clear()
        history.append(entry)
        if rho > best:
            best = rho
            best_state = copy.deepcopy(learner.model.state_dict())

    window: dict[str, list[float]] = {}
    start = time.perf_counter() - elapsed
    learner.model.train()
    # GPSR: pre-train the VAE on many images first.
    if config.method == "gpsr" and pretrained < config.pretrain_steps:
        images = np.concatenate([d.frames for d in (pretrain_demos or train_demos)])
        if config.augment_scale:
            H, W = network.image_size
            images = resize_frames(images, (min(H * config.augment_scale, images.shape[1]),
                                            min(W * config.augment_scale, images.shape[2])))
        rng = np.random.default_rng(config.seed + 1)
        aug_rng = np.random.default_rng(config.seed + 2)
        with tqdm(total=config.pretrain_steps, initial=pretrained, desc="gpsr: pre-train VAE",
                  disable=not show_progress, unit="step") as bar:
            while pretrained < config.pretrain_steps:
                batch = images[rng.integers(0, len(images), config.pretrain_batch)]
                if augment is not None:
                    from sonographer.models.augment import augment_batch
                    batch = augment_batch(batch, aug_rng, augment)
                logs = learner.pretrain_step(preprocess_images(batch, network))
                pretrained += 1
                check_finite_logs(logs, pretrained, config, "VAE pre-training")
                bar.update(1)
                if pretrained % 50 == 0:
                    bar.set_postfix(logs)
        for p in learner.model.vae.parameters():
            p.requires_grad_(False)
    elif config.method == "gpsr":
        for p in learner.model.vae.parameters():
            p.requires_grad_(False)

    with tqdm(total=config.steps, initial=step, desc=f"train {config.method}", disable=not show_progress,
              unit="step") as bar:
        while step < config.steps:
            if stop_after is not None and step >= stop_after:
                elapsed = time.perf_counter() - start
                checkpoint = write(final=False)
                return TrainResult(path=out, checkpoint=checkpoint, history=history, seconds=elapsed)
            extra = None
            if config.method == "mi-gpsr" and config.mine_extra:
                extra = sampler.images(sampler.rng.integers(0, len(sampler.frames), config.mine_extra))
            logs = learner.step(*sampler.batch(config.batch_pairs), extra=extra)
            step += 1
            check_finite_logs(logs, step, config)
            for k, v in logs.items():
                window.setdefault(k, []).append(v)
            bar.update(1)
            if step % 25 == 0:
                bar.set_postfix({k: f"{v:.3g}" for k, v in logs.items()} | (
                    {"val": f"{history[-1]['val_spearman']:.2f}"} if history else {}))
            if step % config.val_every == 0 or step == config.steps:
                validate()
            if step % config.checkpoint_every == 0 and step < config.steps:
                elapsed = time.perf_counter() - start
                write(final=False)
    elapsed = time.perf_counter() - start
    checkpoint = write(final=True)
    return TrainResult(path=out, checkpoint=checkpoint, history=history, seconds=elapsed)
