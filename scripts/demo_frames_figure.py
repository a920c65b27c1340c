"""A row of a recorded demonstration's frames at chosen times, as one PNG (to look at what a reward saw).

Each tile is the frame nearest the requested time, enlarged, captioned with its time and its number of
black columns (every pixel 0: that part of the probe face has no contact).  Usage::

    python scripts/demo_frames_figure.py --demo runs/demos_station/vessel_seen_test/vessel_seen_01.igs.mha \\
        --times 3.0 3.6 4.0 -1 --out frames.png

A negative time counts from the end (-1: the last frame).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def nearest_frames(timestamps_s: np.ndarray, times_s: list[float]) -> list[int]:
    """Index of the frame nearest each time (s, from the first frame's timestamp); a negative time picks
    the frame that many from the end (-1: the last)."""
    timestamps_s = np.asarray(timestamps_s, float)
    elapsed = timestamps_s - timestamps_s[0]
    return [len(elapsed) + int(t) if t < 0 else int(np.argmin(np.abs(elapsed - t))) for t in times_s]


def frames_figure(frames: np.ndarray, timestamps_s: np.ndarray, indices: list[int], scale: int = 2) -> np.ndarray:
    """The tiles of ``frames`` (N, rows, cols) uint8 at ``indices`` side by side, each enlarged ``scale``
    times with a caption strip; a uint8 image (rows * scale + 28, len(indices) * (cols * scale + 8))."""
    import cv2

    from sonographer.models.augment import black_columns

    elapsed = np.asarray(timestamps_s, float) - float(timestamps_s[0])
    tiles = []
    for i in indices:
        frame = frames[i]
        tile = cv2.resize(frame, (frame.shape[1] * scale, frame.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
        tile = cv2.copyMakeBorder(tile, 24, 4, 4, 4, cv2.BORDER_CONSTANT, value=255)
        caption = f"t={elapsed[i]:.1f}s, {black_columns(frame)} black cols"
        cv2.putText(tile, caption, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 0, 1)
        tiles.append(tile)
    return np.hstack(tiles)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demo", required=True, help="one demonstration (.igs.mha sequence file)")
    parser.add_argument("--times", nargs="+", type=float, required=True, metavar="T",
                        help="seconds from the first frame; negative: frames from the end (-1: the last)")
    parser.add_argument("--scale", type=int, default=2, help="enlargement of each tile (default 2)")
    parser.add_argument("--out", required=True, help="PNG path")
    args = parser.parse_args(argv)

    import cv2

    from sonographer.errors import SonographerError
    from sonographer.models.datasets import load_demonstration
    from sonographer.reporting import atomic_write_bytes, check_output_path

    try:
        if args.scale < 1:
            raise SonographerError(f"--scale must be >= 1, got {args.scale}")
        if any(t < 0 and t != int(t) for t in args.times):
            raise SonographerError(f"--times {args.times}: a negative time counts whole frames from the end "
                                   "(-1: the last); give a whole number")
        out = check_output_path(args.out, [args.demo])
        if out.suffix.lower() != ".png":
            raise SonographerError(f"--out must be a .png path, got {args.out}")
        demo = load_demonstration(args.demo)
        indices = nearest_frames(demo.timestamps_s, args.times)
        if any(not 0 <= i < len(demo) for i in indices):
            raise SonographerError(f"--times {args.times}: a negative time counts frames from the end; "
                                   f"the demonstration has {len(demo)} frames")
        image = frames_figure(demo.frames, demo.timestamps_s, indices, args.scale)
        ok, png = cv2.imencode(".png", image)
        if not ok:
            raise SonographerError(f"could not encode the figure for {out}")
        atomic_write_bytes(out, png.tobytes())
    except SonographerError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {out}: frames {indices}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
