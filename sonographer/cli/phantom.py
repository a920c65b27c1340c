"""``sonographer phantom``: a picture of a phantom's geometry and a few example B-mode images.

Examples::

    sonographer phantom --list
    sonographer phantom --phantom kidney_seen --out kidney.png --report kidney.json
"""

from __future__ import annotations

import argparse



def register(subparsers) -> None:
    """Adds ``sonographer phantom``."""
    p = subparsers.add_parser(
        "phantom", help="draw a phantom's geometry and example images, or list the phantoms",
        description="Draw the tissue labels of a built-in phantom (top view at the target depth, the target "
                    "plane, the perpendicular plane) and three example B-mode images (target view, cross "
                    "view, 8 mm off target); or list the phantoms with --list.")
    p.add_argument("--phantom", default=None, help="phantom name")
    p.add_argument("--list", action="store_true", help="list the built-in phantoms and exit")
    p.add_argument("--preset", default=None, help="imaging preset (default: by phantom kind)")
    p.add_argument("--out", default=None, help="output PNG")
    p.add_argument("--report", default=None, help="write a JSON report here")
    p.set_defaults(func=run_phantom)


def run_phantom(args: argparse.Namespace) -> int:

    from sonographer.errors import SonographerError
    from sonographer.imaging.phantoms import get_phantom, list_phantoms
    from sonographer.reporting import check_output_path, write_json_report

    if args.list:
        for name in list_phantoms(include_calibration=True):
            ph = get_phantom(name)
            print(f"{name:20s} {ph.kind:11s} {ph.material:4s} target {ph.target_kind:5s}  {ph.description}")
        print("and randomized training phantoms <kind>_random_<seed> (kind vessel, kidney or heart; any seed >= 0),"
              " e.g. heart_random_0: see sonographer.imaging.random_phantoms")
        return 0
    if not args.phantom or not args.out:
        raise SonographerError("give --phantom NAME and --out PNG (or --list)")
    phantom = get_phantom(args.phantom)
    out = check_output_path(args.out, suffixes=(".png",), flag="--out")
    if args.report:
        check_output_path(args.report, [out], suffixes=(".json",), flag="--report")
    report = draw_phantom(phantom, out, args.preset)
    if args.report:
        write_json_report(args.report, report)
    print(f"wrote {out}")
    return 0


def draw_phantom(phantom, out, preset_name: str | None = None) -> dict:
    """Draws the figure to ``out`` (PNG) and returns a report dict."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import ListedColormap

    from sonographer.geometry import PROBE_WIDTH_M, probe_pose_from_vector, probe_vector_from_pose
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.presets import default_preset_name, get_preset
    from sonographer.reporting import atomic_write_bytes

    preset = get_preset(preset_name or default_preset_name(phantom.kind))
    L, W, H = phantom.box_size_m
    X_t = phantom.target_pose_Ph()
    v = probe_vector_from_pose(X_t)
    if phantom.target_kind == "line" and (phantom.kind != "calibration" or getattr(phantom, "vessels", ())):
        p_c, _ = phantom.centerline_Ph()
        target_depth = -p_c[2]
    elif phantom.target_kind == "point":
        target_depth = -phantom.center_Ph[2]
    else:
        target_depth = 0.02
    n_t = len(phantom.tissues)
    cmap = ListedColormap(plt.cm.tab10(np.linspace(0, 1, 10))[:n_t])
    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    # Top view: the inclusions projected over the block's depth (highest label along each vertical).
    xs = np.linspace(-L / 2, L / 2, 320)
    ys = np.linspace(-W / 2, W / 2, 200)
    top = np.zeros((ys.size, xs.size), dtype=np.uint8)
    for depth in np.arange(0.0005, H, 0.001):
        top = np.maximum(top, phantom.labels_grid(
            np.column_stack([np.zeros_like(ys), ys, np.full_like(ys, -depth)]),
            np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])))
    axes[0, 0].imshow(top, origin="lower", cmap=cmap, vmin=-0.5, vmax=n_t - 0.5,
                      extent=[-L / 2 * 1e3, L / 2 * 1e3, -W / 2 * 1e3, W / 2 * 1e3])
    axes[0, 0].set_title(f"top view (inclusions over all depths); target {target_depth * 1e3:.0f} mm deep",
                         fontsize=9)
    axes[0, 0].set_xlabel("x_Ph (mm)")
    axes[0, 0].set_ylabel("y_Ph (mm)")
    half = PROBE_WIDTH_M / 2
    ex = X_t[:3, 0]
    axes[0, 0].plot([(v[0] - half * ex[0]) * 1e3, (v[0] + half * ex[0]) * 1e3],
                    [(v[1] - half * ex[1]) * 1e3, (v[1] + half * ex[1]) * 1e3], "w-", lw=2, label="target view")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    # Target plane and the perpendicular plane (labels), as the probe would see them.
    X_cross = probe_pose_from_vector(v[0], v[1], 0.0, 0.0, 0.0, v[5] + np.pi / 2)
    for ax, X, title in ((axes[0, 1], X_t, "target plane (labels)"), (axes[0, 2], X_cross, "cross plane (labels)")):
        g = preset.geometry(200, 200)
        P = g.pixel_centers_in(X)
        lab = phantom.labels(P)
        im = ax.imshow(lab, cmap=cmap, vmin=-0.5, vmax=n_t - 0.5,
                       extent=[-g.width_m / 2 * 1e3, g.width_m / 2 * 1e3, g.depth_m * 1e3, 0])
        ax.set_title(title)
        ax.set_xlabel("x_I (mm)")
        ax.set_ylabel("depth (mm)")
    cbar = fig.colorbar(im, ax=axes[0, 2], ticks=range(n_t))
    cbar.ax.set_yticklabels([t.name for t in phantom.tissues])
    # Example images.
    sim = BModeSimulator(phantom, preset)
    off = probe_pose_from_vector(v[0] + 0.008 * np.sin(v[5]), v[1] - 0.008 * np.cos(v[5]), 0.0, 0.0, 0.0, v[5])
    means = {}
    for ax, X, title in ((axes[1, 0], X_t, "target view"), (axes[1, 1], X_cross, "cross view"),
                         (axes[1, 2], off, "8 mm off target")):
        img = sim.image(X, 5.0)
        means[title] = float(img.mean())
        g = sim.geometry
        ax.imshow(img, cmap="gray", vmin=0, vmax=255,
                  extent=[-g.width_m / 2 * 1e3, g.width_m / 2 * 1e3, g.depth_m * 1e3, 0])
        ax.set_title(f"B-mode: {title}")
        ax.set_xlabel("x_I (mm)")
        ax.set_ylabel("depth (mm)")
    fig.suptitle(f"{phantom.name}: {phantom.description}", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
    return {"command": "phantom", "phantom": phantom.name, "kind": phantom.kind, "material": phantom.material,
            "box_size_mm": (phantom.box_size_m * 1e3).tolist(), "target_kind": phantom.target_kind,
            "target_pose_vector_mm_deg": [*(v[:3] * 1e3), *np.degrees(v[3:])], "preset": preset.name,
            "tissues": [t.name for t in phantom.tissues], "example_mean_grey": means,
            "description": phantom.description, "out": str(out)}
