"""Figures of the analysis commands (matplotlib, Agg; PNG bytes written atomically)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np


def _save(fig, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    from sonographer.reporting import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_steps(runs: dict[str, object], path: str | Path) -> Path:
    """Force against time for each labelled :class:`~sonographer.analysis.runs.StepRun` (true force solid,
    sensed dotted when it differs, desired dashed)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for k, (label, r) in enumerate(runs.items()):
        color = f"C{k}"
        ax.plot(r.t, r.force, color=color, label=f"{label}: true force")
        if np.max(np.abs(r.force_sensed - r.force)) > 1e-9:
            ax.plot(r.t, r.force_sensed, ":", color=color, label=f"{label}: sensed")
        if k == 0:
            ax.plot(r.t, r.f_des, "k--", lw=0.8, label="desired")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("contact force along z_I (N)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def plot_bode(frds: list, path: str | Path, title: str = "") -> Path:
    """python-control Bode plot (Hz, dB) of measured responses (FRD) and/or linear models."""
    import control

    plt = _plt()
    omega = None
    for f in frds:
        if isinstance(f, control.FrequencyResponseData):
            omega = f.omega
    cplt = control.bode_plot(frds, omega, Hz=True, dB=True, deg=True)
    fig = cplt.figure
    fig.set_size_inches(7, 5)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_lateral(report: dict, path: str | Path) -> Path:
    """Position along x_I and contact force around a lateral step."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4), sharex=True)
    t, t0 = report["_t"], report["_t_step"]
    a1.plot(t - t0, report["_x_mm"])
    a1.axhline(report["step_mm"], color="k", ls="--", lw=0.8)
    a1.set_ylabel("x along x_I (mm)")
    a2.plot(t - t0, report["_force"])
    a2.axhline(report["force_N"], color="k", ls="--", lw=0.8)
    a2.set_ylabel("force (N)")
    a2.set_xlabel("time since the step (s)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.set_xlim(-0.3, None)
    fig.tight_layout()
    return _save(fig, path)


def plot_heatmap(values: np.ndarray, stable: np.ndarray, margin_N: np.ndarray, x_labels: list[str],
                 y_labels: list[str], x_name: str, y_name: str, value_name: str, path: str | Path) -> Path:
    """One heatmap (rows y, columns x) of ``values``; unstable cells hatched, each cell annotated with its
    margin to the 25 N bound (25 N minus the worst peak force, N)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(x_labels), 1.0 + 0.7 * len(y_labels)))
    im = ax.imshow(values, cmap="viridis", origin="lower", aspect="auto")
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if not stable[i, j]:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="xx", color="r", lw=0))
            ax.text(j, i, f"{values[i, j]:.2g}\n{margin_N[i, j]:+.1f} N", ha="center", va="center", fontsize=7,
                    color="w")
    ax.set_xticks(range(len(x_labels)), x_labels, fontsize=7)
    ax.set_yticks(range(len(y_labels)), y_labels, fontsize=7)
    ax.set_xlabel(x_name, fontsize=8)
    ax.set_ylabel(y_name, fontsize=8)
    fig.colorbar(im, ax=ax, label=value_name)
    ax.set_title("worst over the other axes\n(value; margin to 25 N; hatched: unstable)", fontsize=7)
    fig.tight_layout()
    return _save(fig, path)
