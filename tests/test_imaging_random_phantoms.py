"""Randomized training phantoms: names, determinism, the documented ranges, valid geometry."""

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.imaging.phantoms import get_phantom, list_phantoms
from sonographer.imaging.random_phantoms import (
    build_random_phantom, parse_random_phantom_name, random_phantom_name)

SEEDS = range(40)


def test_names_parse_and_build_through_get_phantom():
    assert random_phantom_name("heart", 12) == "heart_random_12"
    assert parse_random_phantom_name("kidney_random_3") == ("kidney", 3)
    assert parse_random_phantom_name("kidney_seen") is None
    assert parse_random_phantom_name("liver_random_1") is None
    ph = get_phantom("vessel_random_5")
    assert ph.name == "vessel_random_5" and ph.kind == "vessel" and ph.material == "gel"
    assert "vessel_random_5" not in list_phantoms()  # the built-in list stays the six named phantoms


@pytest.mark.parametrize("bad", ["heart_random_", "heart_random_x", "liver_random_1", "heart_random_-1",
                                 "heart_random_01"])
def test_bad_names_are_refused_with_the_pattern(bad):
    with pytest.raises(SonographerError) as err:
        get_phantom(bad)
    assert "<kind>_random_<seed>" in str(err.value)


def test_random_phantom_name_refuses_unknown_kinds_and_negative_seeds():
    with pytest.raises(SonographerError):
        random_phantom_name("liver", 1)
    with pytest.raises(SonographerError):
        random_phantom_name("heart", -1)


@pytest.mark.parametrize("kind", ["vessel", "kidney", "heart"])
def test_equal_seeds_give_equal_phantoms_and_other_seeds_other_ones(kind):
    a = build_random_phantom(f"{kind}_random_4")
    b = build_random_phantom(f"{kind}_random_4")
    c = build_random_phantom(f"{kind}_random_5")
    assert a.description == b.description and a.texture == b.texture
    assert c.texture != a.texture and c.description != a.description
    # Never the texture of a built-in phantom (their seeds are below 100).
    assert a.texture.seed >= 100000


def test_vessel_draws_stay_in_the_documented_ranges():
    for seed in SEEDS:
        ph = build_random_phantom(f"vessel_random_{seed}")
        target, other = ph.vessels
        assert ph.target_index == 0
        assert 3.5e-3 <= target.diameter_m <= 7.0e-3 and 3.0e-3 <= other.diameter_m <= 7.0e-3
        for v in (target, other):
            assert 0.024 <= -v.center_Ph[2] <= 0.040 and abs(v.inclination_rad) <= np.deg2rad(5.0) + 1e-12
        # The vessels lie on opposite sides, 24-30 mm apart, and do not touch.
        assert target.center_Ph[1] * other.center_Ph[1] < 0
        assert 0.024 <= abs(target.center_Ph[1] - other.center_Ph[1]) <= 0.030
        assert 150.0 <= ph.texture.scatterer_density_per_mm3 <= 1000.0
        assert 0.0 <= ph.texture.clump_fraction <= 0.3


@pytest.mark.parametrize("kind", ["kidney", "heart"])
def test_organs_lie_inside_the_block_below_the_surface(kind):
    for seed in range(8):
        ph = build_random_phantom(f"{kind}_random_{seed}")
        center = np.asarray(ph.center_Ph)
        assert np.all(np.abs(center[:2]) <= 0.004 + 1e-12) and abs(ph.yaw_rad) <= np.deg2rad(20.0) + 1e-12
        # A column of points through the organ's centre: block material at the top (the organ never
        # reaches the surface), organ tissue at the centre, block material again at the bottom.
        z = np.linspace(-0.002, -0.058, 113)
        column = np.column_stack([np.full_like(z, center[0]), np.full_like(z, center[1]), z])
        labels = ph.labels(column)
        block = ph.tissue_index(ph.material)
        assert labels[0] == block and labels[-1] == block
        assert labels[np.argmin(np.abs(z - center[2]))] not in (0, block)
        # The standard pose is the organ's: at its centre, turned by its yaw.
        pose = ph.standard_pose_Ph()
        np.testing.assert_allclose(pose[:2, 3], center[:2], atol=1e-12)
