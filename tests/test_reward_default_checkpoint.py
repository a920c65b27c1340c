"""The shipped default checkpoints: they load, are small, score fast and prefer the standard plane."""

import numpy as np
import pytest

from sonographer.demos.expert import offset_pose
from sonographer.models.scoring import DEFAULT_CHECKPOINTS, RewardScorer, default_checkpoint


def standard_plane_and_off_target_rewards(scorer: RewardScorer, phantom_name: str, gain_db: float | None = None):
    """Rewards (4,) of 128 x 128 images of ``phantom_name`` at its standard pose, 10 mm to the side, 6 mm to the
    side and turned 40 deg, and turned 60 deg (``gain_db`` overrides the preset's gain)."""
    from sonographer.demos.recording import lowered_to_contact
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import default_preset_name, get_preset

    phantom = get_phantom(phantom_name)
    preset = get_preset(default_preset_name(phantom.kind), gain_db=gain_db)
    sim = BModeSimulator(phantom, preset, geometry=preset.geometry(128, 128), seed=0)
    X_PhT = phantom.target_pose_Ph()
    offsets = [(0, 0, 0, 0, 0), (0, 0.010, 0, 0, 0), (0, 0.006, 0, 0, np.deg2rad(40)), (0, 0, 0, 0, np.deg2rad(60))]
    images = np.stack([sim.image(lowered_to_contact(offset_pose(X_PhT, np.array(o)), 0.001), 5.0) for o in offsets])
    return scorer.score(images)


@pytest.mark.parametrize("anatomy", sorted(DEFAULT_CHECKPOINTS))
def test_default_checkpoint_prefers_the_standard_plane(anatomy):
    path = default_checkpoint(anatomy)
    assert path.stat().st_size < 5e6
    scorer = RewardScorer.from_checkpoint(path)
    assert scorer.method == "mi-gpsr" and scorer.image_shape == (128, 128)
    r = standard_plane_and_off_target_rewards(scorer, f"{anatomy}_seen")
    assert np.all((r >= 0) & (r <= 1))
    assert r[0] > 0.7 and r[0] > r[1:].max() + 0.2, r


MULTI_PHANTOM_RECIPES = {  # anatomy: (phantoms trained on, member row shifts); models/recipes/*_multi.yaml
    "vessel": (13, None),                    # seen + 12 randomized phantoms, unshifted
    "heart": (13, [-2, -1, 0, 1, 2]),        # seen + 12 randomized phantoms, shift-jittered
    "kidney": (19, [-2, -1, 0, 1, 2]),       # seen + 12 randomized + 6 small-sinus-margin kidneys, shift-jittered
}


@pytest.mark.parametrize("anatomy", sorted(DEFAULT_CHECKPOINTS))
def test_multi_phantom_checkpoint_prefers_the_unseen_phantoms_standard_plane(anatomy):
    """The multi-phantom ensemble (the seen and randomized phantoms at 66 dB, display-gain augmentation
    p = 0.5; seeds 0-4; models/recipes/mi_gpsr_<anatomy>_multi.yaml) on the unseen phantom at 48 dB."""
    from sonographer.models.checkpoint import load_checkpoint

    path = default_checkpoint(anatomy, multi_phantom=True)
    assert path.stat().st_size < 5e6 and path != default_checkpoint(anatomy)  # shipped beside the default
    checkpoint = load_checkpoint(path)
    assert checkpoint.method == "mi-gpsr" and checkpoint.calibration is not None
    assert [m["seed"] for m in checkpoint.info["members"]] == [0, 1, 2, 3, 4]  # the documented recipe
    assert checkpoint.train["augment_gain_p"] == 0.5
    phantoms, shifts = MULTI_PHANTOM_RECIPES[anatomy]
    assert len({name.rsplit("_", 1)[0] for name in checkpoint.info["train_demonstrations"]}) == phantoms
    assert checkpoint.member_shift_rows == shifts
    assert checkpoint.tilt_prior is not None
    r = standard_plane_and_off_target_rewards(RewardScorer(checkpoint), f"{anatomy}_unseen", gain_db=48.0)
    assert np.all((r >= 0) & (r <= 1))
    assert r[0] > 0.7 and r[0] > r[1:].max() + 0.2, r


@pytest.mark.parametrize("multi_phantom", [False, True])
@pytest.mark.parametrize("anatomy", sorted(DEFAULT_CHECKPOINTS))
def test_the_calibration_report_shipped_beside_a_checkpoint_describes_that_checkpoint(anatomy, multi_phantom):
    """``<checkpoint>.calibration.json`` (the ``reward calibrate`` report) must be the shipped file's own."""
    import json

    from sonographer.models.checkpoint import load_checkpoint

    path = default_checkpoint(anatomy, multi_phantom=multi_phantom)
    report = json.loads(path.with_name(path.stem + ".calibration.json").read_text())["calibration"]
    calibration = load_checkpoint(path).calibration
    assert (report["low"], report["high"]) == (calibration["low"], calibration["high"])
    assert report["demonstrations"] == calibration["demonstrations"]
