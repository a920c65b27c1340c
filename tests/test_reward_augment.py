"""Augmentation with the paper's settings: each transformation's effect, probabilities, seeding."""

import dataclasses

import numpy as np
import pytest

from sonographer.models.augment import AugmentConfig, augment_batch, augment_image

OFF = AugmentConfig(blur_p=0, sharpen_p=0, noise_p=0, brightness_p=0, gamma_p=0, crop_p=0, flip_p=0)


def _only(**kwargs):
    return dataclasses.replace(OFF, **kwargs)


def _image():
    rng = np.random.default_rng(0)
    return rng.integers(40, 200, (64, 48), dtype=np.uint8)


def test_paper_defaults():
    c = AugmentConfig()
    assert (c.blur_sigma, c.sharpen_amount, c.noise_sigma, c.brightness, c.gamma) == (
        (0.25, 1.5), (10.0, 30.0), (1.0, 10.0), (-25.0, 25.0), (0.5, 3.0))
    assert (c.blur_p, c.sharpen_p, c.noise_p, c.brightness_p, c.gamma_p, c.flip_p) == (0.1,) * 6
    assert (c.crop_scale, c.crop_p) == ((0.8, 0.9), 0.5)


def test_all_off_is_identity_and_input_is_untouched():
    image = _image()
    copy = image.copy()
    out = augment_image(image, np.random.default_rng(1), OFF)
    np.testing.assert_array_equal(out, image)
    np.testing.assert_array_equal(image, copy)


def test_flip_is_horizontal():
    image = _image()
    out = augment_image(image, np.random.default_rng(1), _only(flip_p=1.0))
    np.testing.assert_array_equal(out, image[:, ::-1])


def test_brightness_shifts_within_range():
    image = np.full((8, 8), 100, np.uint8)
    shifts = [int(augment_image(image, np.random.default_rng(s), _only(brightness_p=1.0))[0, 0]) - 100
              for s in range(50)]
    assert min(shifts) >= -25 and max(shifts) <= 25 and np.std(shifts) > 5


def test_gain_change_is_the_log_compressions_offset_with_clipping():
    # -18 dB (66 -> 48 dB) at an 88 dB dynamic range: 255 / 88 * 18 = 52.2 grey levels darker; the
    # dim speckle below that clips to black, as the synthesizer's compression does.
    image = np.array([[10, 100, 250]], np.uint8)
    out = augment_image(image, np.random.default_rng(0), _only(gain_p=1.0, gain_db=(-18.0, -18.0)))
    np.testing.assert_array_equal(out, [[0, round(100 - 18 * 255 / 88), round(250 - 18 * 255 / 88)]])
    bright = augment_image(image, np.random.default_rng(0), _only(gain_p=1.0, gain_db=(6.0, 6.0)))
    assert bright[0, 2] == 255 and bright[0, 0] == round(10 + 6 * 255 / 88)
    assert AugmentConfig().gain_p == 0.0  # off by default: not one of the paper's transformations


def test_contact_loss_blackens_one_edge_band_within_the_width_range():
    image = np.full((16, 40), 100, np.uint8)
    sides, widths = set(), []
    for seed in range(60):
        out = augment_image(image, np.random.default_rng(seed), _only(contact_loss_p=1.0, contact_loss_width=(0.1, 0.5)))
        dark = (out == 0).all(axis=0)
        width = int(dark.sum())
        assert 4 <= width <= 20  # 0.1 and 0.5 of 40 columns
        left = bool(dark[:width].all())
        assert left or dark[40 - width:].all()  # contiguous from one edge
        assert (out[:, ~dark] == 100).all()  # the rest untouched
        sides.add(left)
        widths.append(width)
    assert sides == {True, False} and np.std(widths) > 2
    assert AugmentConfig().contact_loss_p == 0.0  # off by default: not one of the paper's transformations


def test_gamma_keeps_black_and_white_and_changes_midtones():
    image = np.array([[0, 128, 255]], np.uint8)
    outs = np.stack([augment_image(image, np.random.default_rng(s), _only(gamma_p=1.0)) for s in range(20)])
    assert np.all(outs[:, 0, 0] == 0) and np.all(outs[:, 0, 2] == 255)
    assert outs[:, 0, 1].min() < 100 and outs[:, 0, 1].max() > 150


def test_crop_is_vertical_only():
    # Columns differ, rows are equal: a vertical crop + resize keeps every row identical.
    image = np.tile(np.arange(0, 240, 5, dtype=np.uint8)[None, :], (64, 1))
    out = augment_image(image, np.random.default_rng(2), _only(crop_p=1.0))
    np.testing.assert_array_equal(out, image)
    # Rows differ: the crop magnifies vertically by 1/0.9 - 1/0.8.
    ramp = np.tile(np.arange(64, dtype=np.uint8)[:, None] * 3, (1, 16))
    out = augment_image(ramp, np.random.default_rng(2), _only(crop_p=1.0)).astype(float)
    slope = np.polyfit(np.arange(64), out[:, 0], 1)[0]
    assert 3 * 0.8 - 0.1 < slope < 3 * 0.9 + 0.1


def test_blur_and_noise_and_sharpen_change_texture_in_the_right_direction():
    image = _image().astype(float)
    rough = lambda im: np.abs(np.diff(im.astype(float), axis=1)).mean()
    blurred = augment_image(image.astype(np.uint8), np.random.default_rng(3), _only(blur_p=1.0))
    sharpened = augment_image(image.astype(np.uint8), np.random.default_rng(3), _only(sharpen_p=1.0))
    assert rough(blurred) < rough(image) < rough(sharpened)
    flat = np.full((64, 64), 128, np.uint8)
    noisy = augment_image(flat, np.random.default_rng(3), _only(noise_p=1.0)).astype(float)
    assert 0.8 < noisy.std() < 10.5


def test_probabilities_and_seeding():
    images = np.stack([_image()] * 400)
    a = augment_batch(images, np.random.default_rng(7))
    b = augment_batch(images, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    changed = np.mean([not np.array_equal(x, images[0]) for x in a])
    # P(no transformation) = 0.9^6 * 0.5 = 0.266.
    assert changed == pytest.approx(1 - 0.9**6 * 0.5, abs=0.07)
    assert a.dtype == np.uint8 and a.shape == images.shape


def test_black_columns_counts_only_columns_that_are_zero_throughout():
    from sonographer.models.augment import black_columns, blacken_edge_band

    image = np.full((4, 6), 9, np.uint8)
    image[:, :2] = 0
    image[1:, 5] = 0  # one pixel of column 5 is not black: column 5 has contact
    assert black_columns(image) == 2
    assert black_columns(blacken_edge_band(np.full((4, 6), 9, np.uint8), 3, False)) == 3
