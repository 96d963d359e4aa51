"""``export``: axes presets, resampling, the fade to zero, files Blender reads, meshes, bad input."""
from pathlib import Path

import numpy as np
import OpenEXR
import pytest
from shapes import leaning_bump

from vdm_mitsuba import axes
from vdm_mitsuba.brush import Brush
from vdm_mitsuba.cli import main
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.export import RESOLUTIONS, circle_fade, export_brush, prepare
from vdm_mitsuba.exchange.images import read_exr, write_exr
from vdm_mitsuba.exchange.meshes import read_mesh
from vdm_mitsuba.grid import grid_faces, rest_positions, vdm_to_vertices
from vdm_mitsuba.stamp import Dab, stamp
from vdm_mitsuba.vdm import pixel_positions

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "leaning_bump.exr"


@pytest.mark.parametrize("preset", axes.PRESETS)
def test_presets_are_rotations_that_round_trip(preset):
    m = axes.MATRICES[preset]
    np.testing.assert_allclose(m @ m.T, np.eye(3))
    assert np.isclose(np.linalg.det(m), 1)
    vdm = leaning_bump(16)
    np.testing.assert_array_equal(axes.to_blender(axes.from_blender(vdm, preset), preset), vdm)


def test_text2vdm_preset_matches_the_authors_geometry():
    """Build an authors'-style file from their plane's geometry (XZ plane, normal +Y, pixel (i, j)
    at x = 1 - (2j + 1)/W, z = 1 - (2i + 1)/H, RGB = xyz offsets) and check that --in-axes
    text2vdm turns it into the same surface in Blender's brush frame (X = -x, Y = z, Z = y)."""
    r = 32
    c = (2 * np.arange(r) + 1) / r
    z, x = np.meshgrid(1 - c, 1 - c, indexing="ij")
    rest = np.stack([x, np.zeros_like(x), z], axis=-1)
    # Their sculpt: a bump rising along +y, leaning towards -x (brush +X), peaking at x = -0.2 (brush X = 0.2).
    w = np.clip(1 - ((x + 0.2) ** 2 + z ** 2) / 0.3, 0, None) ** 2
    displaced = rest + np.stack([-0.25 * w, 0.6 * w, 0.05 * w], axis=-1)
    theirs = (displaced - rest).astype(np.float32)
    expected = np.stack([-displaced[..., 0], displaced[..., 2], displaced[..., 1]], axis=-1).reshape(-1, 3)
    np.testing.assert_allclose(vdm_to_vertices(axes.to_blender(theirs, "text2vdm")), expected, atol=1e-6)
    peak = np.unravel_index(np.argmax(axes.to_blender(theirs, "text2vdm")[..., 2]), (r, r))
    assert pixel_positions(r)[peak][0] > 0  # the peak sits on the brush's +X side


def test_flips_negate_the_written_x_and_y():
    vdm = leaning_bump(16)
    flipped = axes.from_blender(vdm, "3dcoat", flip_x=True, flip_y=True)
    np.testing.assert_array_equal(flipped, vdm * np.array([-1, -1, 1], np.float32))


def test_fade_is_exactly_zero_from_the_inscribed_circle_and_on_the_border():
    r = np.linalg.norm(pixel_positions(256), axis=-1)
    fade = circle_fade(256, 0.1)
    end = 1 - 1 / 256
    assert (fade[r >= end] == 0).all() and (fade[r <= end - 0.1] == 1).all()
    assert ((fade > 0) & (fade < 1))[(r > end - 0.1) & (r < end)].all()
    faded = prepare(np.ones((128, 128, 3), np.float32), 256)
    assert (faded[0] == 0).all() and (faded[:, -1] == 0).all()


def test_brush_inside_the_fade_is_unchanged_and_resampling_is_blenders_lookup():
    vdm = leaning_bump(128)
    np.testing.assert_array_equal(prepare(vdm), vdm)  # zero beyond radius 0.7: the fade changes nothing
    big = prepare(vdm, 256)
    # Each 128-pixel centre lies midway between two 256-pixel centres in x and in y.
    np.testing.assert_allclose(big.reshape(128, 2, 128, 2, 3).mean(axis=(1, 3)), vdm, atol=2e-3)


def test_export_writes_what_blender_reads(tmp_path):
    write_exr(tmp_path / "in.exr", leaning_bump(128))
    export_brush(tmp_path / "in.exr", tmp_path / "f.exr")
    export_brush(tmp_path / "in.exr", tmp_path / "h.exr", half=True)
    for name, dtype in (("f.exr", np.float32), ("h.exr", np.float16)):
        with OpenEXR.File(str(tmp_path / name)) as exr:
            assert exr.header()["compression"] == OpenEXR.ZIP_COMPRESSION
            assert sorted(exr.channels()) == ["RGB"]
            assert exr.channels()["RGB"].pixels.dtype == dtype
    np.testing.assert_array_equal(read_exr(tmp_path / "f.exr"), leaning_bump(128))
    np.testing.assert_array_equal(read_exr(tmp_path / "h.exr"), leaning_bump(128).astype(np.float16).astype(np.float32))


@pytest.mark.parametrize("compression", [OpenEXR.ZIP_COMPRESSION, OpenEXR.NO_COMPRESSION])
def test_reads_blender_baker_files(tmp_path, compression):
    """The VDM Brush Baker's default file: half, RGB, ZIP or no compression."""
    pixels = leaning_bump(128).astype(np.float16)
    with OpenEXR.File({"compression": compression, "type": OpenEXR.scanlineimage}, {"RGB": pixels}) as exr:
        exr.write(str(tmp_path / "baked.exr"))
    np.testing.assert_array_equal(read_exr(tmp_path / "baked.exr"), pixels.astype(np.float32))
    export_brush(tmp_path / "baked.exr", tmp_path / "out.exr", half=True)
    np.testing.assert_array_equal(read_exr(tmp_path / "out.exr"), pixels.astype(np.float32))


def test_export_mesh_stamp_and_baked_grid_agree(tmp_path):
    """export --ply, a radius-1 stamp of the exported brush on its rest grid, and the brush's own
    baked grid are the same surface inside the unit disk (where all three are defined)."""
    export_brush(SCENE, tmp_path / "brush.exr", ply=tmp_path / "brush.ply", obj=tmp_path / "brush.obj")
    vdm = read_exr(tmp_path / "brush.exr")
    baked = vdm_to_vertices(vdm)
    exported, faces = read_mesh(tmp_path / "brush.ply")
    from_obj, _ = read_mesh(tmp_path / "brush.obj")
    rest = rest_positions(vdm.shape[0])
    stamped, _ = stamp(rest, grid_faces(vdm.shape[0]), vdm, [Dab((0.0, 0.0, 0.0), 1.0)])
    inside = np.linalg.norm(rest, axis=1) < 1
    assert len(exported) == len(baked) and (faces == grid_faces(vdm.shape[0])).all()
    for mesh in (exported, from_obj, stamped):
        assert np.abs(mesh[inside] - baked[inside]).max() < 1e-5
    np.testing.assert_allclose(vdm, read_exr(SCENE), atol=1e-3)  # the fade hardly touches this brush


def test_obj_has_a_uv_per_vertex(tmp_path):
    export_brush(SCENE, tmp_path / "brush.exr", obj=tmp_path / "brush.obj")
    lines = (tmp_path / "brush.obj").read_text().splitlines()
    assert sum(line.startswith("vt ") for line in lines) == 128 * 128
    first_face = next(line for line in lines if line.startswith("f "))
    assert first_face.split()[1].count("/") == 1


def assert_refused(capsys, code, folder, *words):
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, err
    assert sorted(p.name for p in folder.iterdir()) == ["in.exr"], "nothing may be written"


@pytest.mark.parametrize("extra,words", [
    (["--resolution", "100"], ["--resolution 100", "power of two"]),
    (["--resolution", "4096"], ["--resolution 4096", "2048"]),
    (["--axes", "zbrush"], ["--axes 'zbrush'", "blender, text2vdm, 3dcoat"]),
    (["--in-axes", "maya"], ["--in-axes 'maya'"]),
    (["--axes", "3dcoat", "--half"], ["--half", "32-bit"]),
    (["--fade-width", "2"], ["--fade-width 2"]),
])
def test_bad_flags_are_refused(tmp_path, capsys, extra, words):
    write_exr(tmp_path / "in.exr", leaning_bump(128))
    code = main(["export", str(tmp_path / "in.exr"), "--out", str(tmp_path / "out.exr"),
                 "--ply", str(tmp_path / "out.ply"), *extra])
    assert_refused(capsys, code, tmp_path, *words)


def test_non_zero_border_is_refused_without_the_fade(tmp_path, capsys):
    vdm = leaning_bump(128)
    vdm[0, 5, 2] = 0.02
    write_exr(tmp_path / "in.exr", vdm)
    code = main(["export", str(tmp_path / "in.exr"), "--out", str(tmp_path / "out.exr"), "--no-fade"])
    assert_refused(capsys, code, tmp_path, "in.exr", "0.02", "exactly zero; drop --no-fade to fade the brush")
    assert main(["export", str(tmp_path / "in.exr"), "--out", str(tmp_path / "out.exr")]) == 0
    assert read_exr(tmp_path / "out.exr")[0].max() == 0


def test_off_size_input_needs_a_resolution(tmp_path, capsys):
    write_exr(tmp_path / "in.exr", leaning_bump(100))
    code = main(["export", str(tmp_path / "in.exr"), "--out", str(tmp_path / "out.exr")])
    assert_refused(capsys, code, tmp_path, "in.exr", "100x100", "; pass --resolution N to resample it")
    assert main(["export", str(tmp_path / "in.exr"), "--out", str(tmp_path / "out.exr"), "--resolution", "128"]) == 0
    assert read_exr(tmp_path / "out.exr").shape == (128, 128, 3) and 128 in RESOLUTIONS


def test_text2vdm_round_trip_through_the_cli(tmp_path):
    write_exr(tmp_path / "in.exr", leaning_bump(128))
    assert main(["export", str(tmp_path / "in.exr"), "--out", str(tmp_path / "t.exr"), "--axes", "text2vdm"]) == 0
    assert main(["export", str(tmp_path / "t.exr"), "--out", str(tmp_path / "b.exr"), "--in-axes", "text2vdm"]) == 0
    np.testing.assert_array_equal(read_exr(tmp_path / "b.exr"), leaning_bump(128))
    assert np.abs(read_exr(tmp_path / "t.exr")[..., 1]).max() == pytest.approx(0.5, rel=1e-3)  # the normal is in G



def test_the_api_names_its_keywords(tmp_path):
    """Brush.export's refusals name its keywords as a Python call gives them; the CLI names its flags."""
    def refusal(vdm, **keywords):
        with pytest.raises(InputError) as raised:
            Brush(vdm).export(tmp_path / "out.exr", **keywords)
        return str(raised.value), raised.value.keyword

    bump = leaning_bump(128)
    assert refusal(bump, fade_width=2) == ("fade_width = 2: expected a width in brush radii in (0, 1]", "fade_width")
    assert refusal(bump, resolution=100) == (
        "resolution = 100: expected a power of two from 128 to 2048 (128, 256, 512, 1024, 2048, the sizes Blender's "
        "VDM Brush Baker writes)", "resolution")
    assert refusal(bump, axes="zbrush") == ("axes = 'zbrush': expected one of blender, text2vdm, 3dcoat", "axes")
    assert refusal(bump, axes="3dcoat", half=True) == (
        "half: 3D-Coat reads only 32-bit EXRs as vector displacement; drop half=True for axes='3dcoat'", "half")
    assert refusal(leaning_bump(100))[0] == (
        "brush: 100x100 pixels is not a power of two from 128 to 2048 (the sizes Blender's VDM Brush Baker writes); "
        "pass resolution=N to resample it")
    bump[0, 5, 2] = 0.02
    assert refusal(bump, fade_width=0)[0] == (
        "brush: border pixels reach 0.02 brush radii, but Blender repeats the border (texture extension EXTEND) so it "
        "must be exactly zero; drop fade_width=0 to fade the brush to zero at its inscribed circle")
    assert list(tmp_path.iterdir()) == []
