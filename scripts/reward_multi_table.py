"""Collects scripts/reward_multi_phantom.sh's evaluation reports into one table (markdown + JSON).

Each ``<tag>_<method>_<anatomy>.<split>.json`` is the evaluation of a calibrated checkpoint; its ``raw``
section holds the uncalibrated figures.  Usage: ``python scripts/reward_multi_table.py OUT_DIR`` (writes
OUT_DIR/table.json and OUT_DIR/table.md and prints the markdown).
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reward_table import write_table  # noqa: E402  (the same table layout)

SPLITS = ("seen_test", "unseen")


def split_figures(report: dict) -> dict:
    """Spearman, raw and calibrated last-frame rewards (mean and min over demonstrations) of one report."""
    raw_lows = list(report["raw"]["last_frame_reward_per_demonstration"].values())
    lows = [d["last_frame_reward"] for d in report["demonstrations"]]
    return {"spearman": report["spearman"], "last_frame_reward": report["raw"]["last_frame_reward"],
            "min_last_frame_reward": min(raw_lows), "calibrated_last_frame_reward": report["last_frame_reward"],
            "calibrated_min_last_frame_reward": min(lows), "count": len(lows)}


def main(out_dir: str) -> None:
    out = Path(out_dir)
    rows = []
    for path in sorted(out.glob("*.seen_test.json")):
        stem = path.name.split(".")[0]
        tag, method, anatomy = stem.split("_", 2)
        row = {"model": stem, "tag": tag, "method": method, "anatomy": anatomy}
        for split in SPLITS:
            report = out / f"{stem}.{split}.json"
            if report.exists():
                row[split] = split_figures(json.loads(report.read_text()))
        train = out / f"{stem}.train.json"
        if train.exists():
            row["train_seconds"] = json.loads(train.read_text())["seconds"]
        rows.append(row)
    order = {"ptr": 0, "gpsr": 1, "mi-gpsr": 2}
    rows.sort(key=lambda r: (r["anatomy"], order.get(r["method"], 9), r["tag"]))

    write_table(out, rows, "model")

if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/rand")
