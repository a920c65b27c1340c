"""Writes ``tests/data/station_press_regression.json``: logged force and probe pose of the press run.

The regression test (tests/test_station_press.py) compares a fresh run of the same press (default
scenario, 5 N for 3 s, slide 40 mm at 10 mm/s) with these stored values.  Regenerate only after an
intentional change of the station or controller:

    python scripts/make_station_regression.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from station_press_common import PRESS_SLIDE, REGRESSION_TIMES_S  # noqa: E402

from sonographer.diagrams.press import RunPress  # noqa: E402
from sonographer.geometry import probe_vector_from_pose  # noqa: E402
from sonographer.scenario import load_scenario  # noqa: E402


def sample(result, times):
    """Force (N) and probe pose vector (x, y, z m; rx, ry, rz rad) at the log samples nearest ``times``."""
    rows = []
    for t in times:
        i = int(np.argmin(np.abs(result.t - t)))
        X = np.eye(4)
        X[:3, :3] = result.R_WI[i]
        X[:3, 3] = result.p_WI[i]
        rows.append({"t_s": float(result.t[i]), "contact_force_N": float(result.force[i]),
                     "probe_pose": [float(v) for v in probe_vector_from_pose(X)],
                     "safety_stopped": bool(result.stopped[i] > 0.5)})
    return rows


def main() -> None:
    result = RunPress(load_scenario(), PRESS_SLIDE)
    data = {"command": "python scripts/make_station_regression.py",
            "options": PRESS_SLIDE.__dict__,
            "tolerances": {"contact_force_N": 5e-3, "position_m": 1e-5, "angle_rad": 1e-4},
            "tolerance_note": "runs are bit-identical on one machine; these bounds allow for other CPUs and BLAS "
                              "builds and are about 100x a 10 ms change of the inertia refresh period",
            "samples": sample(result, REGRESSION_TIMES_S)}
    out = ROOT / "tests" / "data" / "station_press_regression.json"
    out.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
