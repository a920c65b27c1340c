"""Regenerates tests/data/analysis_regression.json (pinned step-response and sensing figures of
tests/test_analysis_regression.py).  Run only after an intentional change of the station, the controller,
the sensing models or the analysis runs: ``python scripts/make_analysis_regression.py``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sonographer.analysis.runs import run_force_steps
from sonographer.scenario import load_scenario

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "analysis_regression.json"
STEP_FORCES = (2.0, 5.0, 10.0)
STEP_HOLDS = {"hold_s": 1.0, "first_hold_s": 1.2}
SENSED_FORCES = (5.0,)
SENSED_HOLD_S = 2.5
SAMPLE_TIMES_S = (1.2, 1.9, 2.1, 2.4, 2.9, 3.4, 3.8)


def samples(run, times) -> list[float]:
    """The true force at the log samples nearest to ``times``."""
    return [float(run.force[int(np.argmin(np.abs(run.t - t)))]) for t in times]


def ideal_run():
    return run_force_steps(load_scenario("default"), STEP_FORCES, **STEP_HOLDS)


def sensed_run():
    scenario = load_scenario("default")
    scenario.sensing.mode = "joint_torque"
    return run_force_steps(scenario, SENSED_FORCES, first_hold_s=SENSED_HOLD_S)


def settled(run) -> dict[str, float]:
    """Mean and std of the true and the sensed force over the last second."""
    w = run.t >= run.t[-1] - 1.0
    return {"mean_true_N": float(np.mean(run.force[w])), "std_true_N": float(np.std(run.force[w])),
            "mean_sensed_N": float(np.mean(run.force_sensed[w])), "std_sensed_N": float(np.std(run.force_sensed[w])),
            "max_force_N": run.max_force_N}


def main() -> None:
    ideal = ideal_run()
    sensed = sensed_run()
    data = {"steps": ideal.steps, "sample_times_s": list(SAMPLE_TIMES_S), "forces_N": samples(ideal, SAMPLE_TIMES_S),
            "sensed": settled(sensed), "sensed_forces_N": samples(sensed, SAMPLE_TIMES_S[:5])}
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
