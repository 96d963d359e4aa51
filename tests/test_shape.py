"""Painted initial shapes and masks (vdm_mitsuba.shape) against shapes built by hand."""
import numpy as np
import pytest

from vdm_mitsuba.errors import InputError
from vdm_mitsuba.initial import spike_vdm
from vdm_mitsuba.shape import painted_height, painted_mask, painted_vdm, soften
from vdm_mitsuba.vdm import pixel_positions


def disc_layer(size=64, radius=0.4, grey=255, alpha=255):
    inside = np.linalg.norm(pixel_positions(size), axis=-1) < radius
    layer = np.zeros((size, size, 4), np.uint8)
    layer[inside] = (grey, grey, grey, alpha)
    return layer, inside


def test_height_is_coverage_times_brightness_and_erased_pixels_add_nothing():
    layer, inside = disc_layer(grey=128, alpha=255)
    height = painted_height(layer)
    assert np.allclose(height[inside], 128 / 255) and not height[~inside].any()
    layer[..., 3] = 0  # erased everywhere: the colour stays, the coverage is gone
    assert not painted_height(layer).any()


def test_painted_disc_rises_by_strength_along_the_normal_only():
    layer, inside = disc_layer()
    vdm = painted_vdm(painted_height(layer), 64, strength=0.3)
    assert np.allclose(vdm[..., 2][inside], 0.3) and not vdm[..., 2][~inside].any()
    assert not vdm[..., :2].any()


def test_lean_shears_sideways_by_amount_times_height():
    layer, inside = disc_layer()
    straight = painted_vdm(painted_height(layer), 64, strength=0.5)
    leaned = painted_vdm(painted_height(layer), 64, strength=0.5, direction=90, amount=0.8)
    assert np.allclose(leaned[..., 2], straight[..., 2])
    assert np.allclose(leaned[..., 1], 0.8 * straight[..., 2], atol=1e-7)  # 90 degrees: towards +Y
    assert np.allclose(leaned[..., 0], 0, atol=1e-7)
    west = painted_vdm(painted_height(layer), 64, strength=0.5, direction=180, amount=1.0)
    assert np.allclose(west[..., 0], -straight[..., 2], atol=1e-7)


def test_base_shape_is_added_resampled_and_the_border_is_zero():
    base = spike_vdm(32)
    vdm = painted_vdm(np.zeros((64, 64), np.float32), 32, base=base)
    assert np.array_equal(vdm[1:-1, 1:-1], base[1:-1, 1:-1])
    full = painted_vdm(np.ones((64, 64), np.float32), 32, strength=0.2)
    assert not np.concatenate([full[0], full[-1], full[:, 0], full[:, -1]]).any()
    assert np.allclose(full[1:-1, 1:-1, 2], 0.2)


def test_softness_spreads_the_stroke_and_keeps_its_volume():
    layer, inside = disc_layer(radius=0.3)
    height = painted_height(layer)
    soft = soften(height, 0.1)
    assert soft[~inside].max() > 0 and soft.max() < 1
    assert np.isclose(soft.sum(), height.sum(), rtol=1e-3)


def test_mask_is_where_anything_is_painted():
    layer, inside = disc_layer(grey=10, alpha=40)
    assert np.array_equal(painted_mask(layer) > 0, inside)


def test_bad_paintings_are_input_errors():
    with pytest.raises(InputError, match="expected a square painting"):
        painted_height(np.zeros((32, 48, 4), np.uint8))
    with pytest.raises(InputError, match="RGBA"):
        painted_mask(np.zeros((32, 32), np.uint8))
    with pytest.raises(InputError, match="strength"):
        painted_vdm(np.zeros((32, 32)), 16, strength=-1)
