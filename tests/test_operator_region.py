"""The operator's scan region: over the target, clear of the other vessel, seeded, and its CLI flags."""

import numpy as np
import pytest

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.geometry import PROBE_WIDTH_M, probe_pose_from_vector
from sonographer.imaging.phantoms import GridPoints, VesselPhantom, get_phantom, list_phantoms
from sonographer.planning.operator_region import (OperatorRegionConfig, operator_region_Ph, region_contains,
                                                  region_mm)
from sonographer.planning.scan_path import plan_scan_path
from sonographer.planning.scan_setup import check_region_mm, set_scan_region
from sonographer.scenario import load_scenario

VESSEL_HALF_LENGTH_M = OperatorRegionConfig().vessel_half_length_mm * 1e-3
SEEDS = range(12)
RANDOM = [f"{kind}_random_{k}" for kind in ("vessel", "kidney", "heart") for k in range(6)]


def _vessel_points(phantom, index, half_length_m, across_m=0.0, n=81):
    """Top-view points (k, 2) on vessel ``index``'s centreline over |x| <= half_length_m, shifted across it
    by -across_m, 0, +across_m (the lumen's edges)."""
    v = phantom.vessels[index]
    d = v.direction()
    t = np.linspace(-half_length_m, half_length_m, n) / d[0]
    line = np.asarray(v.center_Ph)[:2] + t[:, None] * d[:2]
    normal = np.array([-d[1], d[0]]) / np.linalg.norm(d[:2])
    return np.vstack([line + c * across_m * normal for c in (-1, 0, 1)])


def _organ_footprint(phantom, step=0.002):
    """Top-view points (k, 2) over which the organ lies (any label other than air or wax below), 2 mm grid."""
    hx, hy, h = phantom.box_size_m / 2
    xs, ys = np.meshgrid(np.arange(-hx, hx, step), np.arange(-hy, hy, step), indexing="ij")
    top = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    depth = np.column_stack([np.zeros(60), np.zeros(60), -np.linspace(0.0005, 2 * h - 0.0005, 60)])
    organ = np.any(phantom.labels_grid(top, depth) >= 2, axis=1)
    assert organ.sum() > 50
    return top[organ, :2]


@pytest.mark.parametrize("name", list_phantoms() + RANDOM)
def test_region_holds_the_target_and_not_the_other_vessel(name):
    phantom = get_phantom(name)
    for seed in SEEDS:
        region = operator_region_Ph(phantom, seed=seed)
        assert np.allclose(region[:, 2], 0.0)
        assert np.all(np.abs(region[:, :2]) <= phantom.box_size_m[:2] / 2)
        if isinstance(phantom, VesselPhantom):
            t = phantom.target_index
            r = phantom.vessels[t].diameter_m / 2
            assert region_contains(region, _vessel_points(phantom, t, VESSEL_HALF_LENGTH_M, r)).all(), seed
            for k in range(len(phantom.vessels)):
                if k != t:  # the other vessel's centreline over the whole block, 1 mm clear of the region
                    other = _vessel_points(phantom, k, phantom.box_size_m[0] / 2, n=321)
                    assert not region_contains(region, other, tolerance_m=0.001).any(), seed
        else:
            assert region_contains(region, _organ_footprint(phantom)).all(), seed


def test_region_is_seeded_and_moves_with_the_seed():
    phantom = get_phantom("vessel_unseen")
    a, b = operator_region_Ph(phantom, seed=5), operator_region_Ph(phantom, seed=5)
    assert np.array_equal(a, b)
    others = [operator_region_Ph(phantom, seed=s) for s in range(6)]
    shifts = [np.abs(o - others[0]).max() for o in others[1:]]
    assert min(shifts) > 1e-5 and max(shifts) < 0.02
    exact = operator_region_Ph(phantom, config=OperatorRegionConfig(position_error_mm=0.0, yaw_error_deg=0.0))
    centre = (exact[0] + exact[2]) / 2
    assert centre[1] == pytest.approx(phantom.vessels[phantom.target_index].center_Ph[1], abs=1e-9)
    assert abs(((a[0] + a[2]) / 2 - centre)[1]) <= 0.003 + 0.0005


def test_region_needs_no_standard_pose_or_centerline(monkeypatch):
    def refuse(self):
        raise AssertionError("the operator region read the ground truth")

    for cls in (type(get_phantom("kidney_seen")), type(get_phantom("heart_seen")), VesselPhantom):
        for method in ("standard_pose_Ph", "target_pose_Ph", "centerline_Ph"):
            monkeypatch.setattr(cls, method, refuse)
    for name in list_phantoms():
        operator_region_Ph(get_phantom(name), seed=1)


def test_too_large_an_error_is_refused():
    with pytest.raises(SonographerError, match="keeps the other vessel out"):
        operator_region_Ph(get_phantom("vessel_unseen"), config=OperatorRegionConfig(position_error_mm=12.0))
    with pytest.raises(SonographerError, match="must be a finite number >= 0"):
        operator_region_Ph(get_phantom("kidney_seen"), config=OperatorRegionConfig(margin_mm=-1.0))


def _image_plane_labels(phantom, X_PhI, depth_m=0.06):
    """Labels (rows, cols) of the image plane of a probe at ``X_PhI``, 0.5 mm grid over the probe width."""
    lateral = np.linspace(-PROBE_WIDTH_M / 2, PROBE_WIDTH_M / 2, 76)
    depths = np.linspace(0.0, depth_m, 121)
    R, p = X_PhI[:3, :3], X_PhI[:3, 3]
    p_a = p + depths[:, None] * R[:, 2]  # z_I is the beam, x_I the probe's long axis
    p_b = lateral[:, None] * R[:, 0]
    return p_a, p_b


@pytest.mark.parametrize("name", ["vessel_seen", "vessel_unseen", "kidney_unseen", "heart_seen"])
def test_swept_frames_image_the_target(name):
    """A kinematic sweep along the eq. 13 path over the operator region: every frame within the vessel's
    stretch shows the target lumen and none shows the other vessel; an organ is in most frames."""
    phantom = get_phantom(name)
    region = operator_region_Ph(phantom, seed=3)
    path = plan_scan_path(region[0], region[1], region[2], PROBE_WIDTH_M, 0.005)
    assert len(path.lines) == (1 if isinstance(phantom, VesselPhantom) else 2)
    shown, other_shown, n = 0, 0, 0
    for start, end in path.lines:
        for s in np.linspace(0.0, 1.0, 15):
            q = start + s * (end - start)
            X = probe_pose_from_vector(q[0], q[1], 0.0, 0.0, 0.0, path.rz)
            if abs(X[2, 2] + 1.0) > 1e-6:  # the beam must point down
                raise AssertionError("probe not pointing down")
            p_a, p_b = _image_plane_labels(phantom, X)
            n += 1
            if isinstance(phantom, VesselPhantom):
                pts = GridPoints(p_a, p_b)
                shown += bool(phantom.vessels[phantom.target_index].inside(pts).any())
                other_shown += sum(bool(v.inside(pts).any()) for k, v in enumerate(phantom.vessels)
                                   if k != phantom.target_index)
            else:
                shown += bool((phantom.labels_grid(p_a, p_b) >= 2).any())
    if isinstance(phantom, VesselPhantom):
        assert shown == n and other_shown == 0
    else:
        assert shown >= 0.6 * n


@pytest.mark.parametrize("name", ["vessel_seen", "vessel_unseen"])
def test_other_vessel_centreline_is_in_no_swept_frame(name):
    """Over 40 operator draws the one-line sweep keeps the other vessel's centreline beyond half the probe
    width (the image's edge) from the sweep line, along the whole line."""
    phantom = get_phantom(name)
    other = next(v for k, v in enumerate(phantom.vessels) if k != phantom.target_index)
    c, d = np.asarray(other.center_Ph)[:2], other.direction()[:2] / np.linalg.norm(other.direction()[:2])
    for seed in range(40):
        region = operator_region_Ph(phantom, seed=seed)
        path = plan_scan_path(region[0], region[1], region[2], PROBE_WIDTH_M, 0.005)
        (a, b), u = path.lines[0], path.step_direction[:2]
        for t in np.linspace(0.0, 1.0, 31):
            q = (a + t * (b - a))[:2]
            across, _ = np.linalg.solve(np.column_stack([u, -d]), c - q)  # q + across u lies on the other line
            assert abs(across) > PROBE_WIDTH_M / 2, (seed, t, across)


def test_set_scan_region_sources_and_points():
    scenario = load_scenario("vessel")
    same, source = set_scan_region(scenario)
    assert same is scenario and source == ("given" if scenario.scan.region_mm else "whole_face")
    given, source = set_scan_region(scenario, [40, -20, -40, -20, -40, 5])
    assert source == "given" and given.scan.region_mm == [[40.0, -20.0], [-40.0, -20.0], [-40.0, 5.0]]
    drawn, source = set_scan_region(scenario, operator=True, operator_seed=2)
    assert source == "operator"
    expected = region_mm(operator_region_Ph(get_phantom(scenario.phantom.name), seed=2))
    assert drawn.scan.region_mm == expected
    assert scenario.scan.region_mm != expected  # the input scenario is left as it was
    from sonographer.diagrams.acquisition import region_points_Ph

    pts = region_points_Ph(drawn, get_phantom(scenario.phantom.name).box_size_m)
    assert np.allclose(pts[:, :2] * 1e3, expected)


@pytest.mark.parametrize("values, fragment", [
    ([40, -20, -40, -20, -40], "six numbers"),
    ([40, -20, -40, float("nan"), -40, 5], "finite"),
    ([90, -20, -40, -20, -40, 5], "off the phantom's top surface"),
    ([40, -20, -40, -20, 0, -20], "not collinear"),
])
def test_bad_region_points_are_refused(values, fragment):
    with pytest.raises(SonographerError, match=fragment):
        check_region_mm(values, get_phantom("vessel_seen").box_size_m)


def _one_line_error(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "error:" in err[0] and fragment in err[0], err[0]


@pytest.mark.parametrize("flags, fragment", [
    (["--region-mm", "40", "-20", "-40", "inf", "-40", "5"], "not finite"),
    (["--region-mm", "40", "-20", "-40", "-20", "-40"], "expected 6 arguments"),
    (["--region-mm", "40", "-20", "-40", "-20", "-40", "60"], "off the phantom's top surface"),
    (["--region-mm", "40", "-20", "-40", "-20", "-40", "5", "--operator-region"], "not allowed with"),
    (["--operator-seed", "3"], "--operator-seed needs --operator-region"),
    (["--operator-region", "--operator-seed", "-1"], "--operator-seed"),
])
def test_bad_region_flags_are_one_line_and_exit_2(capsys, tmp_path, flags, fragment):
    out = tmp_path / "out"
    _one_line_error(capsys, ["scan", "--phantom", "vessel_seen", *flags, "--out", str(out)], fragment)
    assert not out.exists()
