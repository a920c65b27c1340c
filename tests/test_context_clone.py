"""A Context of the acquisition Diagram cloned mid-scan continues exactly like the original.

Everything that changes during a scan lives in the Context, so a clone taken during the sweep (between a
tick's sample and its commit, even) or during the fine search, advanced by the same time as the
original, gives the same probe pose, contact force, phase, recorded frames and search history.  The
scan is the short vessel scan of tests/test_planning_scan.py over a 20 mm line, with its stand-in
reward model.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import InitializeParams, Simulator

from sonographer.diagrams.acquisition import MakeAcquisitionDiagram
from sonographer.diagrams.station import SetStationInitialConfiguration
from sonographer.planning.phases import SEARCH
from test_planning_scan import DarkBandScorer, short_scan_scenario


def _scenario():
    scenario = short_scan_scenario()
    scenario.scan.region_mm = [[10.0, -30.0], [-10.0, -30.0], [-10.0, 0.0]]  # one 20 mm line over vessel 1
    scenario.planner.rz_step_deg = 30.0
    scenario.planner.rx_min_deg = scenario.planner.rx_max_deg = 0.0
    scenario.planner.candidates = 1
    scenario.fine_search.max_moves = 2
    return scenario


def _start():
    diagram, h = MakeAcquisitionDiagram(_scenario(), DarkBandScorer(), video_period_s=None)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    SetStationInitialConfiguration(h.station, h.station.GetMyMutableContextFromRoot(context), h.q0)
    return diagram, h, simulator


def _snapshot(diagram, h, context):
    sequence = h.recorder.sequence(context)
    return {"time": context.get_time(),
            "X_WI": diagram.GetOutputPort("X_WI").Eval(context).GetAsMatrix4(),
            "contact_force": diagram.GetOutputPort("contact_force").Eval(context).copy(),
            "phase": diagram.GetOutputPort("phase").Eval(context).copy(),
            "search_status": diagram.GetOutputPort("search_status").Eval(context).copy(),
            "n_frames": len(sequence), "frames": sequence.frames, "X_RefImage": sequence.X_RefImage,
            "timestamps": sequence.timestamps_s,
            "history": [(h_["time_s"], h_["reward"], h_["X_WI"]) for h_ in h.supervisor.summary(context)["history"]],
            "discrete_state": [context.get_discrete_state().get_vector(k).CopyToVector()
                               for k in range(context.get_discrete_state().num_groups())]}


def _assert_identical(a, b):
    assert a.keys() == b.keys()
    for key in a:
        if key == "discrete_state":  # every system's, the plant's and the controller's included
            assert len(a[key]) == len(b[key]) and all(np.array_equal(x, y) for x, y in zip(a[key], b[key]))
        elif key == "history":
            assert len(a[key]) == len(b[key])
            for x, y in zip(a[key], b[key]):
                assert x[0] == y[0] and x[1] == y[1] and np.array_equal(x[2], y[2]), key
        else:
            assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), key


def _advance_both(diagram, h, simulator, duration_s):
    """Clones the simulator's context, advances both by ``duration_s``; returns the two snapshots."""
    clone = simulator.get_context().Clone()
    twin = Simulator(diagram, clone)
    twin.Initialize(InitializeParams(suppress_initialization_events=True))  # a continuation, not a new start
    t_end = simulator.get_context().get_time() + duration_s
    simulator.AdvanceTo(t_end)
    twin.AdvanceTo(t_end)
    return _snapshot(diagram, h, simulator.get_context()), _snapshot(diagram, h, twin.get_context())


def test_clone_during_the_sweep_records_the_same_frames():
    diagram, h, simulator = _start()
    start, end = h.sweep_plan.phase_window("slide")
    tick = round(start + 0.4 * (end - start), 2)
    simulator.AdvanceTo(tick + 5e-10)  # the tick's sample is taken, its commit not yet made
    context = simulator.get_context()
    n_before = len(h.recorder.sequence(context))
    assert n_before > 10
    # The clone shares the recorded frames (immutable) instead of copying them.
    clone = context.Clone()
    recorder_state = h.recorder.GetMyContextFromRoot(context).get_abstract_state(0).get_value()
    assert h.recorder.GetMyContextFromRoot(clone).get_abstract_state(0).get_value() is recorder_state
    a, b = _advance_both(diagram, h, simulator, 0.5)
    assert a["n_frames"] >= n_before + 20  # 50 Hz while sliding
    assert a["timestamps"][n_before] == pytest.approx(tick)  # the frame of the tick the clone fell in
    _assert_identical(a, b)


@pytest.mark.slow
def test_clone_during_the_fine_search_finds_the_same_poses():
    diagram, h, simulator = _start()
    phase = diagram.GetOutputPort("phase")
    context = simulator.get_context()
    while int(phase.Eval(context)[0]) != SEARCH:
        assert context.get_time() < 60.0, "the scan did not reach the fine search"
        simulator.AdvanceTo(context.get_time() + 0.1)
    assert h.supervisor.summary(context)["history"] == []
    a, b = _advance_both(diagram, h, simulator, 1.0)
    assert len(a["history"]) >= 1  # the search scored a pose after the clone
    _assert_identical(a, b)
