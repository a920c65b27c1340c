"""Evaluating a reward model on demonstrations: reward curves against the reference 1 - D, Spearman, last frame.

For each demonstration the reference is ``1 - D`` with D the generalized global distance of every frame
to the demonstration's own end pose (eqs. 1-3), using the distance normalization recorded in the
checkpoint (fitted on the training demonstrations) so that held-out demonstrations are measured on the same
scale; D is clipped to [0, 1].  The Spearman rank correlation between the predicted rewards and 1 - D and
the reward of the last frame are reported per demonstration and averaged per phantom.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from sonographer.models.ranking import GlobalDistance, downsample_indices, fit_global_distance, state_differences


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation of two 1-D arrays (NaN when either is constant)."""
    from scipy import stats

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(stats.spearmanr(a, b).statistic)


def evaluate_demonstrations(score: Callable[[np.ndarray], np.ndarray], demos: Sequence,
                            distance: GlobalDistance | None = None, frames_per_demo: int | None = 100
                            ) -> dict:
    """Scores every demonstration and compares with 1 - D.

    Args:
        score: images uint8 (N, rows, cols) -> rewards (N,) in [0, 1] (e.g. ``RewardScorer.score``).
        demos: :class:`~sonographer.models.datasets.Demonstration` objects.
        distance: the normalization of D; fitted on ``demos`` themselves when None.
        frames_per_demo: evaluate on this many evenly spread frames (None: every frame).

    Returns:
        ``{"demonstrations": [{name, phantom, frames, spearman, last_frame_reward, reward, reference,
        frame_index, t_s}], "per_phantom": {phantom: {spearman, spearman_sem, last_frame_reward,
        last_frame_reward_sem, min_last_frame_reward, count}}, "spearman": mean, "spearman_sem",
        "last_frame_reward": mean, "last_frame_reward_sem"}``; ``*_sem`` is the standard error of the mean
        over demonstrations (sample standard deviation / sqrt(n); NaN for fewer than two), the precision
        that a mean over a few demonstrations has.
    """
    diffs = [state_differences(d.X_RefI) for d in demos]
    if distance is None:
        distance = fit_global_distance(diffs)
    results = []
    for demo, diff in zip(demos, diffs):
        keep = downsample_indices(len(demo), frames_per_demo) if frames_per_demo else np.arange(len(demo))
        reference = 1.0 - np.clip(distance(diff[keep]), 0.0, 1.0)
        reward = np.asarray(score(demo.frames[keep]), float)
        results.append({
            "name": demo.name, "phantom": demo.phantom or "unknown", "frames": int(len(demo)),
            "spearman": spearman(reward, reference), "last_frame_reward": float(reward[-1]),
            "reward": reward.tolist(), "reference": reference.tolist(), "frame_index": keep.tolist(),
            "t_s": np.asarray(demo.timestamps_s)[keep].tolist(),
        })
    per_phantom: dict[str, dict] = {}
    for phantom in sorted({r["phantom"] for r in results}):
        rows = [r for r in results if r["phantom"] == phantom]
        per_phantom[phantom] = {
            **_summary(rows),
            "min_last_frame_reward": float(np.min([r["last_frame_reward"] for r in rows])),
            "count": len(rows),
        }
    return {"demonstrations": results, "per_phantom": per_phantom, **_summary(results)}


def last_frame_variants(score: Callable[[np.ndarray], np.ndarray], demos: Sequence,
                        variants: Sequence[Callable[[np.ndarray], np.ndarray]]) -> dict:
    """Each demonstration's last frame changed by every one of ``variants`` and scored.

    Args:
        score: reward of a uint8 stack (N, rows, cols) -> (N,).
        demos: :class:`~sonographer.models.datasets.Demonstration` objects.
        variants: functions of one uint8 image (rows, cols) returning an image of the same shape.

    Returns:
        ``{"demonstrations": [{"name", "rewards": [one per variant]}], "mean": [one per variant]}``.
    """
    rows = []
    for demo in demos:
        last = demo.frames[-1]
        rewards = score(np.stack([variant(last) for variant in variants]))
        rows.append({"name": demo.name, "rewards": [float(v) for v in rewards]})
    return {"demonstrations": rows, "mean": np.mean([r["rewards"] for r in rows], axis=0).tolist()}


def mean_and_sem(values: Sequence[float]) -> tuple[float, float]:
    """Mean and standard error of the mean of the finite values (NaN where there are none / fewer than two)."""
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    mean = float(v.mean()) if len(v) else float("nan")
    sem = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) >= 2 else float("nan")
    return mean, sem


def _summary(rows: Sequence[dict]) -> dict:
    """Mean and standard error of the Spearman and last-frame figures of some demonstrations' rows."""
    out = {}
    for key in ("spearman", "last_frame_reward"):
        out[key], out[f"{key}_sem"] = mean_and_sem([r[key] for r in rows])
    return out


def paired_differences(first: dict, second: dict) -> dict:
    """Second model minus first, demonstration by demonstration, from two :func:`evaluate_demonstrations`
    results on the same demonstrations (matched by name).

    Returns:
        ``{"demonstrations": [{name, phantom, spearman: [first, second, difference], last_frame_reward:
        [...]}], "overall": S, "per_phantom": {phantom: S}}`` with ``S = {key: {mean_difference, sem,
        second_higher, count}}`` for key ``spearman`` and ``last_frame_reward``: the mean of the paired
        differences, its standard error, and on how many demonstrations the second model scores higher.
        Pairing removes what the demonstrations have in common, so a difference far smaller than either
        model's own standard error can still be clear.

    Raises:
        SonographerError: the two results are not on the same demonstrations.
    """
    from sonographer.errors import SonographerError

    a = {r["name"]: r for r in first["demonstrations"]}
    b = {r["name"]: r for r in second["demonstrations"]}
    if set(a) != set(b) or len(a) != len(first["demonstrations"]) or len(b) != len(second["demonstrations"]):
        raise SonographerError("the two evaluations are not on the same demonstrations (names differ or repeat)")
    rows = []
    for name in a:
        row = {"name": name, "phantom": a[name]["phantom"]}
        for key in ("spearman", "last_frame_reward"):
            row[key] = [a[name][key], b[name][key], b[name][key] - a[name][key]]
        rows.append(row)

    def summary(subset: list[dict]) -> dict:
        out = {}
        for key in ("spearman", "last_frame_reward"):
            d = [r[key][2] for r in subset]
            mean, sem = mean_and_sem(d)
            out[key] = {"mean_difference": mean, "sem": sem, "second_higher": int(sum(x > 0 for x in d)),
                        "count": int(sum(np.isfinite(x) for x in d))}
        return out

    phantoms = sorted({r["phantom"] for r in rows})
    return {"demonstrations": rows, "overall": summary(rows),
            "per_phantom": {p: summary([r for r in rows if r["phantom"] == p]) for p in phantoms}}


def plot_reward_curves(evaluation: dict, path, title: str = "") -> None:
    """A figure like the paper's Fig. 10: per demonstration the reward (blue) and 1 - D (orange) over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sonographer.reporting import atomic_write_bytes

    rows = evaluation["demonstrations"]
    n = max(1, len(rows))
    cols = min(3, n)
    lines = int(np.ceil(n / cols))
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 2.8 * lines), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, r in zip(axes.flat, rows):
        ax.plot(r["t_s"], r["reference"], color="tab:orange", label="1 - D (reference)")
        ax.plot(r["t_s"], r["reward"], color="tab:blue", label="reward")
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(f"{r['phantom']} / {r['name']}\nSpearman {r['spearman']:.2f}, last {r['last_frame_reward']:.2f}",
                     fontsize=9)
        ax.set_xlabel("t (s)")
    axes.flat[0].legend(fontsize=8, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format=str(path).rsplit(".", 1)[-1] if "." in str(path) else "png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
