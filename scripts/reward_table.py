"""Collects scripts/reward_experiment.sh's evaluation reports into one table (markdown on stdout + JSON).

Usage: python scripts/reward_table.py OUT_DIR   (writes OUT_DIR/table.json and OUT_DIR/table.md)
"""

import json
import sys
from pathlib import Path


def main(out_dir: str) -> None:
    out = Path(out_dir)
    rows = []
    for path in sorted(out.glob("*.seen_test.json")):
        if ".cal." in path.name:
            continue
        name = path.name.split(".")[0]
        method, anatomy = name.rsplit("_", 1)
        row = {"method": method, "anatomy": anatomy}
        for split in ("seen_test", "unseen"):
            report = out / f"{name}.{split}.json"
            if report.exists():
                data = json.loads(report.read_text())
                lows = [d["last_frame_reward"] for d in data["demonstrations"]]
                row[split] = {"spearman": data["spearman"], "last_frame_reward": data["last_frame_reward"],
                              "min_last_frame_reward": min(lows), "count": len(lows)}
            calibrated = out / f"{name}.cal.{split}.json"
            if calibrated.exists() and split in row:
                data = json.loads(calibrated.read_text())
                row[split]["calibrated_last_frame_reward"] = data["last_frame_reward"]
                row[split]["calibrated_min_last_frame_reward"] = min(
                    d["last_frame_reward"] for d in data["demonstrations"])
        train = out / f"{name}.train.json"
        if train.exists():
            t = json.loads(train.read_text())
            row["train_seconds"] = t["seconds"]
            row["rejected"] = [n for c in t["cleaning"] for n in c.get("rejected_names", [])]
        rows.append(row)
    order = {"ptr": 0, "gpsr": 1, "mi-gpsr": 2}
    rows.sort(key=lambda r: (r["anatomy"], order.get(r["method"], 9)))
    write_table(out, rows, "method")


def _cell(d: dict, key: str) -> str:
    return f"{d[key]:.3f}" if d.get(key) is not None else "-"


def write_table(out: Path, rows: list[dict], label: str) -> None:
    """Writes ``rows`` (dicts with "anatomy", ``label``, optional "seen_test" / "unseen" figures and
    "train_seconds") to out/table.md and out/table.json, and prints the markdown."""
    lines = [f"| anatomy | {label} | seen phantom, unseen demos: Spearman | last frame raw (min) | calibrated (min) "
             "| unseen phantom: Spearman | last frame raw (min) | calibrated (min) | train s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = []
        for split in ("seen_test", "unseen"):
            d = r.get(split, {})
            cells.append(f"{_cell(d, 'spearman')} | {_cell(d, 'last_frame_reward')} ({_cell(d, 'min_last_frame_reward')}) "
                         f"| {_cell(d, 'calibrated_last_frame_reward')} ({_cell(d, 'calibrated_min_last_frame_reward')})")
        seconds = f"{r['train_seconds']:.0f}" if "train_seconds" in r else "-"
        lines.append(f"| {r['anatomy']} | {r[label]} | {cells[0]} | {cells[1]} | {seconds} |")
    text = "\n".join(lines) + "\n"
    (out / "table.md").write_text(text)
    (out / "table.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(text)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/reward_experiment")
