"""EXR round trips, atomic writes, initial shapes and masks, and bad files."""
import numpy as np
import OpenEXR
import pytest
from PIL import Image

from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.atomic import atomic_path
from vdm_mitsuba.exchange.images import read_exr, write_exr
from vdm_mitsuba.initial import initial_vdm, load_initial_vdm, load_mask, spike_vdm


def random_vdm(resolution=16, seed=0):
    return np.random.default_rng(seed).normal(scale=0.3, size=(resolution, resolution, 3)).astype(np.float32)


def test_float32_round_trip_is_exact(tmp_path):
    vdm = random_vdm()
    write_exr(tmp_path / "a.exr", vdm)
    assert np.array_equal(read_exr(tmp_path / "a.exr"), vdm)
    with OpenEXR.File(str(tmp_path / "a.exr")) as exr:
        assert exr.header()["compression"] == OpenEXR.ZIP_COMPRESSION
        assert exr.channels()["RGB"].pixels.dtype == np.float32


def test_half_round_trip_rounds_to_half(tmp_path):
    vdm = random_vdm()
    write_exr(tmp_path / "h.exr", vdm, half=True)
    back = read_exr(tmp_path / "h.exr")
    assert back.dtype == np.float32
    assert np.array_equal(back, vdm.astype(np.float16).astype(np.float32))


def test_rgba_exr_is_read_as_rgb(tmp_path):
    vdm = random_vdm()
    rgba = np.concatenate([vdm, np.ones_like(vdm[..., :1])], axis=-1)
    with OpenEXR.File({"compression": OpenEXR.NO_COMPRESSION}, {"RGBA": rgba.astype(np.float16)}) as exr:
        exr.write(str(tmp_path / "rgba.exr"))
    assert np.array_equal(read_exr(tmp_path / "rgba.exr"), vdm.astype(np.float16).astype(np.float32))


def test_interrupted_write_leaves_nothing(tmp_path):
    target = tmp_path / "brush.exr"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("shape, message", [((16, 8, 3), "{path}: expected a square image, got 8x16"),
                                            ((16, 16, 2), "{path}: expected R, G and B channels, found G, R")])
def test_bad_exr_shapes_are_refused(tmp_path, shape, message):
    channels = {"RGB": np.zeros(shape[:2] + (3,), np.float32)} if shape[2] == 3 else \
        {"R": np.zeros(shape[:2], np.float32), "G": np.zeros(shape[:2], np.float32)}
    with OpenEXR.File({}, channels) as exr:
        exr.write(str(tmp_path / "bad.exr"))
    with pytest.raises(InputError) as raised:
        read_exr(tmp_path / "bad.exr")
    assert str(raised.value) == message.format(path=tmp_path / "bad.exr")


def test_nan_in_vdm_is_refused(tmp_path):
    vdm = random_vdm()
    vdm[3, 4, 1] = np.nan
    with OpenEXR.File({}, {"RGB": vdm}) as exr:
        exr.write(str(tmp_path / "nan.exr"))
    with pytest.raises(InputError, match="NaN"):
        read_exr(tmp_path / "nan.exr")


def test_spike_is_central_positive_and_zero_at_border():
    vdm = spike_vdm(64)
    assert vdm[..., :2].max() == 0 and vdm[..., 2].max() > 0.6
    assert vdm[0].max() == 0 and vdm[:, -1].max() == 0
    assert np.unravel_index(vdm[..., 2].argmax(), (64, 64)) in {(31, 31), (31, 32), (32, 31), (32, 32)}


def write_png16(path, pixels):
    """A 16-bit PNG through VTK (Pillow cannot write 16-bit colour)."""
    import pyvista as pv
    import vtk

    image = pv.ImageData(dimensions=(pixels.shape[1], pixels.shape[0], 1))
    image.point_data["png"] = pixels[::-1].reshape(pixels.shape[0] * pixels.shape[1], -1)
    writer = vtk.vtkPNGWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    writer.Write()


@pytest.mark.parametrize("bits", [8, 16])
def test_png_shape_map_follows_paper_convention(tmp_path, bits):
    top = 2 ** bits - 1
    pixels = np.zeros((32, 32, 3), np.uint16 if bits == 16 else np.uint8)
    pixels[8:24, 8:24, 2] = top  # 1 = half the edge length = one brush radius along +Z
    pixels[8:24, 8:24, 0] = top // 3
    pixels[4, 16, 1] = top  # near the top edge: row 0 of the file is +Y
    path = tmp_path / "shape.png"
    if bits == 8:
        Image.fromarray(pixels).save(path)
    else:
        write_png16(path, pixels)
    vdm = load_initial_vdm(path, 32)
    assert vdm[16, 16, 2] == pytest.approx(1.0)
    assert vdm[16, 16, 0] == pytest.approx((top // 3) / top, abs=1e-6)  # 16 bits kept, not rounded to 8
    assert vdm[4, 16, 1] == pytest.approx(1.0)
    assert vdm[0].max() == 0


def test_authors_shape_map_starts_where_their_code_starts(tmp_path):
    """Their code reads the PNG with OpenCV (B, G, R), adds 0.8 x value / 255 to their vertex
    (x, y, z), y their normal; Blender's frame is X = -x, Y = z, normal = y (SPEC section 2)."""
    pixels = np.zeros((32, 32, 3), np.uint8)
    pixels[10:20, 12:18] = (0, 230, 200)  # R, G, B as the file holds them: like their horn.png
    pixels[5, 6] = (51, 102, 153)
    Image.fromarray(pixels).save(tmp_path / "horn.png")
    theirs = 0.8 * pixels[..., ::-1].astype(np.float32) / 255  # their (x, y, z) per pixel
    expected = np.stack([-theirs[..., 0], theirs[..., 2], theirs[..., 1]], axis=-1)
    expected[[0, -1]] = expected[:, [0, -1]] = 0  # the border stays pinned
    vdm = load_initial_vdm(tmp_path / "horn.png", 32, axes="text2vdm")
    np.testing.assert_allclose(vdm, expected, atol=1e-6)
    assert vdm[15, 15, 2] == pytest.approx(0.8 * 230 / 255) and vdm[15, 15, 0] == pytest.approx(-0.8 * 200 / 255)
    plain = load_initial_vdm(tmp_path / "horn.png", 32)  # Blender's channels at full strength
    assert plain[15, 15, 2] == pytest.approx(200 / 255) and plain[15, 15, 1] == pytest.approx(230 / 255)
    with pytest.raises(InputError) as raised:
        load_initial_vdm(tmp_path / "horn.png", 32, axes="zbrush")
    assert (str(raised.value), raised.value.keyword) == (
        "init_axes = 'zbrush': expected one of blender, text2vdm, 3dcoat", "init_axes")  # a run's keyword


def test_grey_png_is_not_a_shape_map(tmp_path):
    Image.fromarray(np.zeros((16, 16), np.uint8)).save(tmp_path / "grey.png")
    with pytest.raises(InputError, match="RGB shape map"):
        load_initial_vdm(tmp_path / "grey.png", 16)


def test_sixteen_bit_grey_mask_and_resampling(tmp_path):
    mask = np.zeros((64, 64), np.uint16)
    mask[16:48, 16:48] = 65535
    Image.fromarray(mask).save(tmp_path / "mask.png")
    resampled = load_mask(tmp_path / "mask.png", 16)
    assert resampled.shape == (16, 16)
    assert resampled[8, 8] == pytest.approx(1.0) and resampled[0, 0] == 0


def test_mask_of_other_aspect_ratio_is_refused(tmp_path):
    Image.fromarray(np.zeros((32, 64), np.uint8)).save(tmp_path / "wide.png")
    with pytest.raises(InputError, match="wide.png.*square"):
        load_mask(tmp_path / "wide.png", 16)


def test_initial_vdm_from_exr_is_resampled(tmp_path):
    write_exr(tmp_path / "init.exr", spike_vdm(64))
    vdm = initial_vdm(str(tmp_path / "init.exr"), 32)
    assert vdm.shape == (32, 32, 3) and vdm[..., 2].max() > 0.5


def test_a_replace_windows_refuses_is_tried_again_there_and_nowhere_else(tmp_path, monkeypatch):
    """Windows refuses to replace a file another process has open (PermissionError) until it lets go."""
    import os
    import sys

    from vdm_mitsuba.exchange import retry

    source, target = tmp_path / "new", tmp_path / "old"
    source.write_text("new")
    target.write_text("old")
    refusals = []
    real = os.replace

    def busy(a, b):  # the reader holds the file for the first two tries
        if len(refusals) < 2:
            refusals.append(b)
            raise PermissionError(13, "Access is denied", str(b))
        real(a, b)

    monkeypatch.setattr(retry.os, "replace", busy)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(PermissionError):
        retry.replace(source, target, wait=0)
    assert len(refusals) == 1 and target.read_text() == "old"
    monkeypatch.setattr(sys, "platform", "win32")
    retry.replace(source, target, wait=0)
    assert len(refusals) == 2 and target.read_text() == "new" and not source.exists()
