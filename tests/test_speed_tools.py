"""The speed tools: the callback timer, the --device flag, and on-demand live images."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.planning.callback_timing import CallbackTimer, TimedCallbacks


def test_timer_charges_exclusive_time_by_phase_and_part():
    clock = iter([0.0, 1.0, 3.0, 10.0])          # outer starts 0, inner 1 .. 3, outer ends 10
    timer = CallbackTimer()
    import sonographer.planning.callback_timing as ct

    real = ct.time.perf_counter
    ct.time.perf_counter = lambda: next(clock)
    try:
        timer.phase = "search"
        timer.call("supervisor", lambda: timer.call("reward", lambda: None))
    finally:
        ct.time.perf_counter = real
    assert timer.seconds[("search", "reward")] == pytest.approx(2.0)
    assert timer.seconds[("search", "supervisor")] == pytest.approx(8.0)   # 10 s less the nested 2 s
    assert timer.by_phase() == {"search": {"supervisor": 8.0, "reward": 2.0}}
    assert timer.calls_by_part() == {"supervisor": 1, "reward": 1}


def test_timed_callbacks_without_a_timer_just_call():
    hook = TimedCallbacks("imaging")
    wrapped = hook.wrap(lambda x: 2 * x)
    assert wrapped(3) == 6
    hook.timer = CallbackTimer()
    assert wrapped(4) == 8 and hook.timer.calls_by_part() == {"imaging": 1}


def test_device_default_is_cpu_and_cuda_without_cuda_is_one_line(capsys):
    import torch

    from sonographer.cli import build_parser, main
    from sonographer.devices import resolve_device

    args = build_parser().parse_args(["scan"])
    assert args.device == "cpu" and resolve_device(args.device) == "cpu"
    assert build_parser().parse_args(["bench", "scan"]).device == "cpu"
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present: --device cuda is accepted here")
    with pytest.raises(SonographerError, match="no CUDA device"):
        resolve_device("cuda")
    assert resolve_device("auto") == "cpu"
    assert main(["scan", "--device", "cuda", "--out", "unused_scan_output"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sonographer: error: --device cuda")


def test_on_demand_images_equal_the_eager_ones_and_are_made_only_when_read():
    from pydrake.common.value import AbstractValue
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

    from sonographer.geometry import ImageGeometry
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.systems.us_image_synthesizer import UsImageSynthesizer

    X_WPh = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.55, -0.05, 0.08])
    X_WI = X_WPh.GetAsMatrix4() @ get_phantom("vessel_seen").target_pose_Ph()
    images, made = [], []
    for on_demand in (False, True):
        b = DiagramBuilder()
        syn = b.AddSystem(UsImageSynthesizer(get_phantom("vessel_seen"), X_WPh, "vascular",
                                             ImageGeometry(depth_m=0.05, rows=48, cols=40)))
        syn.set_on_demand(on_demand)
        pose = b.AddSystem(ConstantValueSource(AbstractValue.Make(RigidTransform(X_WI))))
        force = b.AddSystem(ConstantVectorSource([5.0]))
        b.Connect(pose.get_output_port(), syn.GetInputPort("X_WI"))
        b.Connect(force.get_output_port(), syn.GetInputPort("contact_force"))
        sim = Simulator(b.Build())
        sim.Initialize()
        sim.AdvanceTo(0.1)
        ctx = syn.GetMyContextFromRoot(sim.get_context())
        images.append(np.array(syn.GetOutputPort("bmode_image").Eval(ctx)))
        syn.GetOutputPort("bmode_image").Eval(ctx)       # cached: no second image for the same tick
        made.append(syn.n_images)
    np.testing.assert_array_equal(images[0], images[1])
    assert made == [1 + 5, 1]
