"""Reward-map figure like the paper's Fig. 9: one row per target kind, one column per method."""

from __future__ import annotations

import os

import numpy as np

from sonographer.gridworld.benchmark import METHOD_LABELS, BenchmarkResult
from sonographer.gridworld.criteria import normalize_maps, target_goal_mask
from sonographer.reporting import atomic_write_bytes


def plot_reward_maps(result: BenchmarkResult, path: str | os.PathLike, repetition: int = 0) -> None:
    """Writes the reward maps of one repetition (target) of every method and kind to ``path``.

    Each panel shows the map scaled to [0, 1] (yellow = 1), the demonstrations as red lines, the
    true target cells outlined in white and the protocol's goal (the map's ``|target|`` best cells)
    as cyan crosses.
    The format follows the file name's extension (png, pdf, svg).
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    methods = result.config_methods
    kinds = list(result.kinds)
    size = result.config.size
    fig, axes = plt.subplots(len(kinds), len(methods), figsize=(2.6 * len(methods), 3.3 * len(kinds)),
                             squeeze=False)
    for i, kind in enumerate(kinds):
        res = result.kinds[kind]
        for j, method in enumerate(methods):
            ax = axes[i, j]
            grid = normalize_maps(res.maps[method][repetition : repetition + 1])[0].reshape(size, size)
            ax.imshow(grid, cmap="viridis", vmin=0.0, vmax=1.0, origin="upper")
            for demo in res.demos[repetition]:
                rows, cols = np.divmod(np.asarray(demo), size)
                ax.plot(cols, rows, color="red", linewidth=0.8, alpha=0.8)
            for cell in np.flatnonzero(res.targets[repetition]):
                r, c = divmod(int(cell), size)
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="white", linewidth=1.2))
            peak = np.flatnonzero(target_goal_mask(grid.reshape(1, -1), int(res.targets[repetition].sum()))[0])
            pr, pc = np.divmod(peak, size)
            ax.plot(pc, pr, "x", color="cyan", markersize=6, markeredgewidth=1.5)
            rate = 100.0 * float(res.successes[method].mean())
            ax.set_title(f"{METHOD_LABELS[method].strip()}\n{kind}: {rate:.1f} %", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"Grid-world reward maps (target {repetition} of {result.config.repetitions}, seed {result.seed})",
                 fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fmt = os.path.splitext(str(path))[1].lstrip(".").lower() or "png"
    fig.savefig(buffer, format=fmt, dpi=150)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
