"""Phantoms: names, blocks, tissue labels and ground-truth targets."""

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.geometry import probe_vector_from_pose
from sonographer.imaging.phantoms import get_phantom, list_phantoms


def test_names_and_unknown_name_lists_known_ones():
    names = list_phantoms()
    assert names == ["vessel_seen", "vessel_unseen", "kidney_seen", "kidney_unseen", "heart_seen", "heart_unseen"]
    with pytest.raises(SonographerError) as err:
        get_phantom("liver")
    assert "liver" in str(err.value) and "vessel_seen" in str(err.value)


@pytest.mark.parametrize("name", list_phantoms())
def test_block_fields_and_labels_inside_outside(name):
    ph = get_phantom(name)
    assert ph.kind in ("vessel", "kidney", "heart") and name.startswith(ph.kind)
    assert ph.material == ("gel" if ph.kind == "vessel" else "wax")
    assert ph.target_kind == ("line" if ph.kind == "vessel" else "point")
    L, W, H = ph.box_size_m
    assert ph.box_size_m.shape == (3,) and L > W > 0 and H > 0.05
    # Air above the surface and beyond the block; block material just below the surface corner.
    pts = np.array([[0, 0, 0.001], [L / 2 + 0.001, 0, -0.01], [0, 0, -H - 0.001], [L / 2 - 0.002, W / 2 - 0.002, -0.002]])
    assert ph.labels(pts).tolist() == [0, 0, 0, 1]
    assert ph.tissues[0].name == "air" and ph.tissues[1].name == ph.material


@pytest.mark.parametrize("name", list_phantoms())
def test_grid_labels_equal_pointwise_labels(name):
    ph = get_phantom(name)
    rng = np.random.default_rng(1)
    a = rng.uniform([-0.03, -0.02, -0.05], [0.03, 0.02, 0.0], (40, 3))
    b = rng.uniform(-0.01, 0.01, (30, 3))
    grid = ph.labels_grid(a, b)
    direct = ph.labels(a[:, None, :] + b[None, :, :])
    assert grid.shape == (40, 30)
    # float32 evaluation may flip points within a micrometre of a boundary; allow a handful.
    assert np.mean(grid != direct) < 0.01


def test_vessel_seen_target_is_vessel_1_at_36_mm_and_vessel_2_is_shallower_and_smaller():
    ph = get_phantom("vessel_seen")
    p, u = ph.centerline_Ph()
    assert p[2] == pytest.approx(-0.036) and np.linalg.norm(u) == pytest.approx(1.0) and u[0] > 0
    v1, v2 = ph.vessels
    assert -v2.center_Ph[2] == pytest.approx(0.027) and v2.diameter_m < v1.diameter_m
    lumen = ph.tissue_index("lumen")
    r = v1.diameter_m / 2
    along = p + np.linspace(-0.05, 0.05, 11)[:, None] * u
    assert np.all(ph.labels(along) == lumen)
    ring = p + np.array([[0, 0, r - 2e-4], [0, 0, r + 2e-4], [0, -(r + 2e-4), 0]])
    assert ph.labels(ring).tolist() == [lumen, 1, 1]
    with pytest.raises(SonographerError):
        ph.standard_pose_Ph()


def test_unseen_vessel_is_inclined_and_differs_in_texture():
    seen, unseen = get_phantom("vessel_seen"), get_phantom("vessel_unseen")
    p, u = unseen.centerline_Ph()
    assert p[2] == pytest.approx(-0.027)
    assert np.degrees(np.arcsin(u[2])) == pytest.approx(4.0)
    assert unseen.texture != seen.texture and unseen.texture.clump_fraction > 0
    # The centerline stays in the lumen 40 mm away from mid-length.
    q = p + 0.04 * u
    assert unseen.labels(q) == unseen.tissue_index("lumen")


@pytest.mark.parametrize("name,parts", [("kidney_seen", ["cortex", "medulla", "sinus"]),
                                        ("kidney_unseen", ["cortex", "medulla", "sinus"]),
                                        ("heart_seen", ["myocardium", "chamber"]),
                                        ("heart_unseen", ["myocardium", "chamber"])])
def test_standard_pose_plane_contains_the_organ_long_axis_and_all_parts(name, parts):
    ph = get_phantom(name)
    X = ph.standard_pose_Ph()
    v = probe_vector_from_pose(X)
    assert v[2] == pytest.approx(0.0) and v[3] == pytest.approx(0.0, abs=1e-9)
    assert v[:2] == pytest.approx(np.asarray(ph.center_Ph[:2]))
    assert v[5] == pytest.approx(ph.yaw_rad)
    # Long axis of the organ (x of O) is the probe's long axis x_I.
    assert X[:3, 0] @ ph.X_PhO()[:3, 0] == pytest.approx(1.0)
    from sonographer.geometry import ImageGeometry

    labels = ph.labels(ImageGeometry(depth_m=0.05, rows=200, cols=200).pixel_centers_in(X))
    present = {ph.tissues[i].name for i in np.unique(labels)}
    assert set(parts) <= present
    with pytest.raises(SonographerError):
        ph.centerline_Ph()


def test_seen_and_unseen_organs_differ_in_geometry():
    for kind in ("kidney", "heart"):
        a, b = get_phantom(f"{kind}_seen"), get_phantom(f"{kind}_unseen")
        assert a.center_Ph != b.center_Ph and a.yaw_rad != b.yaw_rad and a.texture != b.texture
