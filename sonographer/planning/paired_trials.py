"""The trials of two ``sonographer experiment`` runs with the same seeds, paired, and what changed.

Trials are matched on (anatomy, phantom rotation, trial index, trial seed); a trial that only one run holds
is listed, never dropped silently.  Per anatomy and overall: trials paired, trials identical (e_d and e_r
equal to 1e-9), and the paired differences (second minus first) of e_d (mm) and e_r (deg), mean and
standard error.  A run is an experiment report (its ``trials``) or its ``.partial.jsonl``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Sequence

from sonographer.errors import DataError

KEY_FIELDS = ("anatomy", "phantom_yaw_deg", "trial", "seed")
#: Paired differences at most this large (mm and deg) count as identical.
IDENTICAL_TOLERANCE = 1e-9


def load_trials(path: str | Path) -> dict[tuple, dict]:
    """The finished trials of one run by (anatomy, rotation, trial, seed); DataError on a malformed file."""
    path = Path(path)
    try:
        text = path.read_text()
        if path.suffix == ".jsonl":
            trials = [json.loads(line) for line in text.splitlines() if line.strip()]
        else:
            trials = json.loads(text)["trials"]
    except (OSError, json.JSONDecodeError) as error:
        raise DataError(f"cannot read the experiment run {path}: {error}") from None
    except (KeyError, TypeError):
        raise DataError(f"{path} has no trials list: not a sonographer experiment report") from None
    out = {}
    for trial in trials:
        missing = [f for f in (*KEY_FIELDS, "e_d_mm", "e_r_deg") if not isinstance(trial, dict) or f not in trial]
        if missing:
            raise DataError(f"{path}: a trial lacks {', '.join(missing)}; is it an experiment report?")
        if trial.get("status", "done") == "done":
            out[tuple(trial[f] for f in KEY_FIELDS)] = trial
    return out


def mean_sem(values: Sequence[float]) -> dict:
    """Mean and standard error of the mean (0 for one value)."""
    n = len(values)
    mean = sum(values) / n
    sem = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n) if n > 1 else 0.0
    return {"mean": mean, "sem": sem}


def summarize(pairs: Sequence[tuple[dict, dict]]) -> dict:
    """Counts and paired differences (second minus first) of (first, second) trials."""
    d_e_d = [b["e_d_mm"] - a["e_d_mm"] for a, b in pairs]
    d_e_r = [b["e_r_deg"] - a["e_r_deg"] for a, b in pairs]
    identical = sum(abs(x) <= IDENTICAL_TOLERANCE and abs(y) <= IDENTICAL_TOLERANCE for x, y in zip(d_e_d, d_e_r))
    return {"paired": len(pairs), "identical": identical, "e_d_mm_difference": mean_sem(d_e_d),
            "e_r_deg_difference": mean_sem(d_e_r)}


def compare_runs(first: dict[tuple, dict], second: dict[tuple, dict]) -> dict:
    """Per trial, per anatomy, overall, and the unpaired trials of two runs (from :func:`load_trials`)."""
    keys = sorted(set(first) & set(second), key=str)
    if not keys:
        raise DataError("the two runs share no trial (anatomy, rotation, trial, seed): were they run with the "
                        "same --seed, anatomies and rotations?")
    rows = [{**dict(zip(KEY_FIELDS, key)), "first": {f: first[key][f] for f in ("e_d_mm", "e_r_deg")},
             "second": {f: second[key][f] for f in ("e_d_mm", "e_r_deg")}} for key in keys]
    anatomies = sorted({key[0] for key in keys})
    return {"difference": "second minus first",
            "overall": summarize([(first[k], second[k]) for k in keys]),
            "anatomies": {a: summarize([(first[k], second[k]) for k in keys if k[0] == a]) for a in anatomies},
            "trials": rows,
            "only_in_first": [dict(zip(KEY_FIELDS, k)) for k in sorted(set(first) - set(second), key=str)],
            "only_in_second": [dict(zip(KEY_FIELDS, k)) for k in sorted(set(second) - set(first), key=str)]}
