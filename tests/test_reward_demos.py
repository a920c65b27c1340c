"""Recording demonstrations: the scripted expert, kinematic and station recording as PLUS sequences."""

import dataclasses
import json

import numpy as np
import pytest

from sonographer.demos.expert import ExpertConfig, plan_demonstration
from sonographer.demos.recording import RecordConfig, lowered_to_contact, record_demonstrations
from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M, probe_pose_from_vector
from sonographer.models.datasets import load_demonstrations
from sonographer.models.ranking import generalized_distances

FAST = ExpertConfig(rate_hz=10.0, hold_s=0.3)


def test_expert_searches_like_a_person_and_is_seeded():
    X_PhT = probe_pose_from_vector(0.0, -0.012, 0.0)
    a = plan_demonstration(X_PhT, "line", seed=3)
    b = plan_demonstration(X_PhT, "line", seed=3)
    np.testing.assert_array_equal(a.X_PhI, b.X_PhI)
    assert np.allclose(np.diff(a.timestamps_s), 0.02)
    lateral = a.offsets[:, 1]
    # Starts away from the target, crosses it (overshoot: the lateral offset changes sign), comes back.
    assert abs(lateral[0]) >= 0.012
    assert np.sign(lateral.min()) != np.sign(lateral.max())
    assert abs(lateral[-1]) < 0.003
    # The yaw overshoots the final yaw before settling (it crosses the final value).
    rz = a.offsets[:, 4] - a.offsets[-1, 4]
    assert np.any(rz > np.deg2rad(2)) and np.any(rz < -np.deg2rad(2))
    (D,), _ = generalized_distances([a.X_PhI])
    assert D[-1] == 0 and D[0] > 0.5 and np.any(np.diff(D) > 0)  # not monotonic: sub-optimal demonstration
    off = plan_demonstration(X_PhT, "line", seed=3, off_target=True)
    assert abs(off.offsets[-1, 1]) >= 0.006 and abs(off.offsets[-1, 4]) >= np.deg2rad(15)


def test_lowered_to_contact_puts_the_whole_face_under_the_surface():
    X = lowered_to_contact(probe_pose_from_vector(0, 0, 0, np.deg2rad(3), np.deg2rad(-5), 0.4), 0.001)
    corners = np.array([[sx * PROBE_WIDTH_M / 2, sy * PROBE_THICKNESS_M / 2, 0, 1] for sx in (-1, 1) for sy in (-1, 1)])
    z = (X @ corners.T)[2]
    assert z.max() == pytest.approx(-0.001)


def test_kinematic_recording_round_trip(tmp_path):
    config = RecordConfig("vessel_seen", count=2, seed=4, off_target=(1,), rows=48, cols=48, mode="kinematic",
                          expert=FAST)
    paths = record_demonstrations(config, tmp_path / "demos", show_progress=False)
    demos = load_demonstrations([tmp_path / "demos"])
    assert [d.name for d in demos] == ["vessel_seen_00", "vessel_seen_01"] == [p.name.split(".")[0] for p in paths]
    for demo in demos:
        assert demo.frames.shape[1:] == (48, 48) and demo.frames.dtype == np.uint8
        assert len(demo.frames) == len(demo.X_RefI) == len(demo.timestamps_s) == len(demo.contact_force_N)
        np.testing.assert_allclose(np.diff(demo.timestamps_s), 0.1, atol=1e-9)
        assert demo.phantom == "vessel_seen" and demo.metadata["mode"] == "kinematic"
        assert demo.frames[-1].mean() > 20  # in contact: the image is not black
    assert [d.metadata["off_target"] for d in demos] == [False, True]
    listing = json.loads((tmp_path / "demos" / "demos.json").read_text())
    assert [d["off_target"] for d in listing["demonstrations"]] == [False, True]


@pytest.mark.slow
def test_station_recording_follows_the_plan(tmp_path):
    config = RecordConfig("vessel_seen", count=1, seed=5, rows=32, cols=32, mode="station",
                          expert=dataclasses.replace(FAST, rate_hz=25.0))
    record_demonstrations(config, tmp_path / "demos", show_progress=False)
    demo = load_demonstrations([tmp_path / "demos"])[0]
    assert demo.metadata["reference_frame"] == "W"
    np.testing.assert_allclose(np.diff(demo.timestamps_s), 0.04, atol=1e-6)
    # The measured force stays near the commanded 5 N; the final pose is the planned one, placed in W.
    assert 3.0 < np.median(demo.contact_force_N) < 7.0
    from sonographer.demos.recording import demo_seed
    from sonographer.demos.station_recording import station_scenario
    from sonographer.diagrams.station import phantom_pose_in_world
    from sonographer.imaging.phantoms import get_phantom

    phantom = get_phantom("vessel_seen")
    plan = plan_demonstration(phantom.target_pose_Ph(), "line", demo_seed(5, 0), config.expert)
    X_WPh = phantom_pose_in_world(station_scenario(config))
    planned = (X_WPh @ plan.X_PhI[-1])[:2, 3]
    assert np.linalg.norm(demo.X_RefI[-1][:2, 3] - planned) < 0.002


def test_expert_fans_about_the_target_depth():
    from sonographer.demos.expert import fan_waypoints, offset_pose

    X_PhT = probe_pose_from_vector(0.01, -0.012, 0.0, 0.0, 0.0, 0.3)
    depth = 0.024
    fan = ExpertConfig(fan_tilt_rad=(np.deg2rad(6), np.deg2rad(14)))
    plan = plan_demonstration(X_PhT, "point", seed=7, config=fan, pivot_depth_m=depth)
    assert len(plan.waypoints) == 7
    tilts = plan.waypoints[3:5, 2]
    # One fan to each side, 6-14 deg.
    assert np.sign(tilts[0]) == -np.sign(tilts[1])
    assert np.all((np.abs(tilts) >= np.deg2rad(6) - 1e-12) & (np.abs(tilts) <= np.deg2rad(14) + 1e-12))
    assert np.max(np.abs(plan.offsets[:, 2])) >= np.deg2rad(6) - 1e-9
    # The beam axis of a fanned pose passes through the revisit's beam axis at the pivot depth.
    def at_depth(offset):
        X_TI = np.linalg.inv(X_PhT) @ offset_pose(X_PhT, offset)
        assert abs(X_TI[2, 3]) < 1e-12  # the face stays on the surface
        return X_TI[:3, 3] + (depth / X_TI[2, 2]) * X_TI[:3, 2]
    revisit = plan.waypoints[2]
    for tilt in (np.deg2rad(10), np.deg2rad(-13)):
        (fan, _) = fan_waypoints(revisit, (tilt, 0.0), depth)
        np.testing.assert_allclose(at_depth(fan), at_depth(revisit), atol=1e-12)
    # Closed form without yaw: a tilt rx moves the face d tan(rx) across.
    (fan, _) = fan_waypoints(np.zeros(5), (np.deg2rad(10), 0.0), depth)
    np.testing.assert_allclose(fan[:2], [0.0, depth * np.tan(np.deg2rad(10))], atol=1e-12)
    # (0, 0), the default, leaves the fan out.
    old = plan_demonstration(X_PhT, "point", seed=7)
    assert len(old.waypoints) == 5 and np.max(np.abs(old.offsets[:, 2])) < np.deg2rad(12)


def test_kinematic_recording_on_a_randomized_phantom_ends_at_its_standard_pose(tmp_path):
    from sonographer.geometry import probe_vector_from_pose
    from sonographer.imaging.phantoms import get_phantom

    phantom = get_phantom("heart_random_1")  # yawed -14 deg, centre off the block's middle
    config = RecordConfig("heart_random_1", count=1, seed=5, rows=48, cols=48, mode="kinematic", expert=FAST)
    record_demonstrations(config, tmp_path / "demos", show_progress=False)
    (demo,) = load_demonstrations([tmp_path / "demos"])
    assert demo.phantom == "heart_random_1"
    final = probe_vector_from_pose(demo.X_RefI[-1])
    target = probe_vector_from_pose(phantom.standard_pose_Ph())
    # Within the expert's human-like scatter (0.5 mm lateral, 0.7 mm along the axis, 1.5 deg yaw).
    assert np.linalg.norm(final[:2] - target[:2]) < 0.0015  # heart_seen's target is 2.4 mm away
    assert abs(np.angle(np.exp(1j * (final[5] - target[5])))) < np.deg2rad(5.0)
