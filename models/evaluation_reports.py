"""Summaries of saved ``sonographer reward evaluate`` reports: tables, reward targets, paired sets.

An evaluation report (JSON) holds the mean ``spearman`` and ``last_frame_reward`` of its demonstrations,
whether the model was ``calibrated``, a ``demonstrations`` list (per demonstration ``name``, ``phantom``,
``spearman``, ``last_frame_reward``) and, for a calibrated model, a ``raw`` section with the uncalibrated
figures.  Nothing here scores images: these functions read reports written earlier.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping, Sequence

from sonographer.errors import DataError, SonographerError

#: The reward targets: on unseen demonstrations of a seen phantom (``seen``) and on an unseen phantom
#: (``unseen``), the least mean Spearman and mean calibrated last-frame reward over a set's demonstrations.
DEFAULT_TARGETS = {"seen": {"spearman": 0.9, "last_frame_reward": 0.9},
                   "unseen": {"spearman": 0.8, "last_frame_reward": 0.9}}


def load_evaluation_report(path: str | Path) -> dict:
    """The report at ``path``; DataError when it cannot be read or is not an evaluation report."""
    try:
        report = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise DataError(f"cannot read the evaluation report {path}: {error}") from None
    if not isinstance(report, dict) or not isinstance(report.get("demonstrations"), list) \
            or "spearman" not in report or "last_frame_reward" not in report:
        raise DataError(f"{path} is not a 'sonographer reward evaluate' report (no spearman, last_frame_reward "
                        "and demonstrations)")
    return report


def parse_labelled(text: str, what: str = "LABEL=REPORT") -> tuple[str, str]:
    """``LABEL=VALUE`` -> (label, value); SonographerError naming the expected form ``what``."""
    label, sep, value = text.partition("=")
    if not sep or not label or not value:
        raise SonographerError(f"expected {what}, got {text!r}")
    return label, value


# ------------------------------------------------------------------------------------------------ table


def table_row(label: str, report: dict) -> dict:
    """One row of the table: the report's model, demonstration count, calibrated Spearman and last-frame
    reward (mean and minimum over demonstrations), and the raw last frame where the report has it."""
    lows = [d["last_frame_reward"] for d in report["demonstrations"]]
    row = {"label": label, "model": report.get("model"), "demos": report.get("demos"), "count": len(lows),
           "calibrated": bool(report.get("calibrated", False)), "spearman": report["spearman"],
           "spearman_sem": report.get("spearman_sem"), "last_frame_reward": report["last_frame_reward"],
           "min_last_frame_reward": min(lows) if lows else None}
    raw = report.get("raw")
    if isinstance(raw, dict):
        raw_lows = list(raw.get("last_frame_reward_per_demonstration", {}).values())
        row["raw_spearman"] = raw.get("spearman")
        row["raw_last_frame_reward"] = raw.get("last_frame_reward")
        row["raw_min_last_frame_reward"] = min(raw_lows) if raw_lows else None
    return row


def _cell(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def table_markdown(rows: Sequence[dict]) -> str:
    """The rows of :func:`table_row` as a markdown table."""
    lines = ["| set | model | demos | Spearman | last frame (min) | raw last frame (min) |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        raw = (f"{_cell(r.get('raw_last_frame_reward'))} ({_cell(r.get('raw_min_last_frame_reward'))})"
               if "raw_last_frame_reward" in r else "-")
        lines.append(f"| {r['label']} | {r['model']} | {r['count']} | {_cell(r['spearman'])} | "
                     f"{_cell(r['last_frame_reward'])} ({_cell(r['min_last_frame_reward'])}) | {raw} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------- targets


def set_summary(path: str | Path) -> dict:
    """Spearman, calibrated last-frame reward and demonstration count of one report; DataError for an
    uncalibrated model (the last-frame targets are for the calibrated reward)."""
    report = load_evaluation_report(path)
    if not report.get("calibrated", False):
        raise DataError(f"{path}: the model is not calibrated; run 'sonographer reward calibrate' and evaluate again")
    return {"spearman": float(report["spearman"]), "last_frame_reward": float(report["last_frame_reward"]),
            "count": len(report["demonstrations"]), "report": str(path)}


def pooled_summary(paths: Sequence[str | Path]) -> dict:
    """The reports' demonstrations pooled: each report's means weighted by its demonstration count (equal
    to the mean over all their demonstrations)."""
    parts = [set_summary(path) for path in paths]
    count = sum(part["count"] for part in parts)
    if count == 0:
        raise DataError(f"{', '.join(map(str, paths))}: no demonstrations")
    pooled = {key: sum(part[key] * part["count"] for part in parts) / count
              for key in ("spearman", "last_frame_reward")}
    return {**pooled, "count": count, "report": ",".join(part["report"] for part in parts)}


def parse_target_set(text: str, kinds: Sequence[str] = tuple(DEFAULT_TARGETS)) -> tuple[str, str, list[str]]:
    """``ANATOMY:KIND=REPORT[,REPORT...]`` -> (anatomy, kind, report paths); SonographerError otherwise."""
    label, sep, paths = text.partition("=")
    anatomy, colon, kind = label.partition(":")
    if not sep or not colon or not anatomy or not paths or "" in paths.split(","):
        raise SonographerError(f"a set must be ANATOMY:KIND=REPORT[,REPORT...], got {text!r}")
    if kind not in kinds:
        raise SonographerError(f"set {text!r}: KIND must be one of {', '.join(kinds)}, got {kind!r}")
    return anatomy, kind, paths.split(",")


def check_targets(sets: Sequence[tuple[str, str, Sequence[str | Path]]],
                  targets: Mapping[str, Mapping[str, float]] = DEFAULT_TARGETS) -> dict:
    """Per set (anatomy, kind, report paths pooled) its figures, targets and which are met (a figure at or
    above its target); the totals over all checked targets."""
    rows = []
    for anatomy, kind, paths in sets:
        figures = pooled_summary(paths)
        goal = {key: float(v) for key, v in targets[kind].items()}
        rows.append({"anatomy": anatomy, "kind": kind, **figures, "targets": goal,
                     "met": {key: figures[key] >= v for key, v in goal.items()}})
    return {"targets": {kind: dict(goal) for kind, goal in targets.items()}, "sets": rows,
            "targets_met": sum(sum(row["met"].values()) for row in rows),
            "targets_checked": sum(len(row["met"]) for row in rows)}


def targets_markdown(result: dict) -> str:
    """The result of :func:`check_targets` as a markdown table; a figure below its target is bold."""
    lines = ["| anatomy | set | demos | Spearman | last frame |", "|---|---|---|---|---|"]
    for row in result["sets"]:
        cells = [f"{row[key]:.3f}" if row["met"][key] else f"**{row[key]:.3f}**"
                 for key in ("spearman", "last_frame_reward")]
        lines.append(f"| {row['anatomy']} | {row['kind']} | {row['count']} | {cells[0]} | {cells[1]} |")
    lines.append(f"\n{result['targets_met']} of {result['targets_checked']} targets met")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------- paired


def _prefixed(report: dict, label: str) -> list[dict]:
    """The report's demonstration rows with names prefixed by the set's label (names repeat across sets)."""
    return [{**row, "name": f"{label}/{row['name']}"} for row in report["demonstrations"]]


def paired_sets(sets: Sequence[tuple[str, str | Path, str | Path]]) -> dict:
    """Second model minus first, per set and pooled over sets.

    Args:
        sets: (label, first model's report, second model's report) per set of demonstrations.

    Returns:
        ``{"sets": {label: S}, "pooled": S, "demonstrations": [...]}`` with ``S`` the ``overall`` summary of
        :func:`sonographer.models.evaluation.paired_differences` (per key ``spearman`` and
        ``last_frame_reward``: mean_difference, sem, second_higher, count).  Each set is paired on its own;
        the pooled figures prefix demonstration names with the set's label.
    """
    from sonographer.models.evaluation import paired_differences

    if len({label for label, _, _ in sets}) != len(sets):
        raise SonographerError("set labels repeat; give every set its own label")
    per_set, first_all, second_all = {}, [], []
    for label, first_path, second_path in sets:
        first, second = load_evaluation_report(first_path), load_evaluation_report(second_path)
        try:
            per_set[label] = paired_differences(first, second)["overall"]
        except SonographerError as error:
            raise SonographerError(f"set {label}: {error}") from None
        first_all += _prefixed(first, label)
        second_all += _prefixed(second, label)
    pooled = paired_differences({"demonstrations": first_all}, {"demonstrations": second_all})
    return {"sets": per_set, "pooled": pooled["overall"], "demonstrations": pooled["demonstrations"]}

