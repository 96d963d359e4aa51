"""The exact UV bake: a displaced plane with UVs baked into the VDM it came from."""
import numpy as np
import pytest

import vdm_mitsuba as vm
from vdm_mitsuba.cli import main
from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import read_exr, write_exr
from vdm_mitsuba.exchange.meshes import write_mesh
from vdm_mitsuba.fitting.bake import UVError, bake
from vdm_mitsuba.grid import grid_faces, grid_uvs, vdm_to_vertices
from vdm_mitsuba.vdm import pixel_positions, sample, zero_border


def overhang_vdm(resolution):
    """A lobe leaning over towards +X (0.3 radii sideways), with a twist along Y."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    g = np.exp(-(x * x + y * y) / 0.3 ** 2)
    return zero_border(np.stack([0.3 * g * g, 0.1 * g * y, 0.6 * g], axis=-1).astype(np.float32))


def edge_plane(count):
    """A count x count grid from edge to edge of [-1, 1]^2 (as Blender's Grid), UVs over [0, 1]^2."""
    k = np.linspace(-1, 1, count)
    y, x = np.meshgrid(k[::-1], k, indexing="ij")
    rest = np.stack([x.ravel(), y.ravel(), np.zeros(count * count)], axis=1)
    return rest, grid_faces(count), ((rest[:, :2] + 1) / 2).astype(np.float32)


def fit(tmp_path, target, resolution, *extra):
    out = tmp_path / "out" / "brush.exr"
    out.parent.mkdir(exist_ok=True)
    code = main(["fit", str(target), "--out", str(out), "--resolution", str(resolution), "--iterations", "1",
                 "--render-res", "16", "--quiet", *extra])
    return code, out


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_bake_is_exact_on_the_mesh_of_a_known_vdm(tmp_path, capsys, suffix):
    vdm = overhang_vdm(48)
    mesh = tmp_path / f"sculpt{suffix}"
    write_mesh(mesh, vdm_to_vertices(vdm), grid_faces(48), grid_uvs(48))
    code, out = fit(tmp_path, mesh, 48)
    assert code == 0
    assert "baked from the mesh's UVs (exact)" in capsys.readouterr().out
    assert np.abs(read_exr(out) - vdm).max() < 1e-6
    assert RunConfig.load(out.with_suffix(".toml")).fit.method == "bake"


def test_bake_at_a_third_of_the_mesh_resolution_takes_the_vertices_on_its_pixel_centres():
    # Pixel (i, j) of an R px VDM sits exactly on vertex (3i + 1, 3j + 1) of a 3R grid.
    vdm = overhang_vdm(96)
    baked = bake(vdm_to_vertices(vdm), grid_faces(96), grid_uvs(96), 32)
    assert np.abs(baked - vdm[1::3, 1::3]).max() < 1e-6


@pytest.mark.parametrize("resolution", [16, 37, 128])
def test_bake_reproduces_an_affine_displacement_at_any_resolution(resolution):
    """Linear interpolation over the triangles is exact for an affine field, whatever the grids."""
    rest, faces, uvs = edge_plane(9)
    field = lambda xy: xy @ np.array([[0.2, -0.1, 0.3], [0.05, 0.15, -0.2]]) + [0.01, 0.02, 0.1]  # noqa: E731
    baked = bake(rest + field(rest[:, :2]), faces, uvs, resolution)
    assert np.abs(baked - field(pixel_positions(resolution))).max() < 1e-6


def test_bake_at_another_resolution_agrees_with_blenders_bilinear_lookup():
    vdm = overhang_vdm(64)
    baked = bake(vdm_to_vertices(vdm), grid_faces(64), grid_uvs(64), 45)
    looked_up = sample(vdm, pixel_positions(45))
    # Triangles and bilinear quads differ by the curvature inside one source pixel only.
    assert np.abs(baked - looked_up).max() < 5e-3
    assert np.abs(baked - looked_up).max() < 0.1 * np.abs(looked_up - sample(vdm, pixel_positions(45) + 2 / 64)).max()


def test_uvs_short_of_the_square_fall_back_to_a_computed_map_or_are_refused(tmp_path, capsys):
    vdm = overhang_vdm(16)
    mesh = tmp_path / "short.obj"
    write_mesh(mesh, vdm_to_vertices(vdm), grid_faces(16), 0.1 + 0.8 * grid_uvs(16))
    code, out = fit(tmp_path, mesh, 16)
    printed = capsys.readouterr().out
    assert code == 0 and "baked through a computed parameterisation (exact; the UVs leave 112 of 16x16 pixel " \
        "centres uncovered" in printed, printed
    assert RunConfig.load(out.with_suffix(".toml")).fit.method == "parameterise"
    # the uniform harmonic map of a grid is its rest positions: the VDM comes back
    assert np.abs(read_exr(out) - vdm).max() < 1e-6
    for written in list(out.parent.iterdir()):
        written.unlink()
    code, out = fit(tmp_path, mesh, 16, "--method", "bake")
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--method bake" in err and "uncovered" in err, err
    assert list(out.parent.iterdir()) == []
    with pytest.raises(InputError) as raised:  # from Python, named by its keyword
        vm.fit(mesh, out=out, method="bake", resolution=16, iterations=1, render_res=16)
    assert str(raised.value).startswith(f"method bake: {mesh}: the UVs leave 112 of 16x16 pixel centres uncovered")
    assert raised.value.keyword == "method" and err.endswith(f"error: --{str(raised.value)}")
    assert list(out.parent.iterdir()) == []


def test_uvs_of_another_plane_are_not_baked(tmp_path, capsys):
    """UVs that cover the square but put the border elsewhere (here turned a quarter) would bake
    a brush displaced by the difference: the computed map is used instead."""
    vdm = overhang_vdm(16)
    uvs = grid_uvs(16)[:, ::-1] * [1, -1] + [0, 1]
    mesh = tmp_path / "turned.ply"
    write_mesh(mesh, vdm_to_vertices(vdm), grid_faces(16), uvs)
    code, out = fit(tmp_path, mesh, 16)
    printed = capsys.readouterr().out
    border = "(exact; the UVs put the mesh's border up to 1.88 radii from where it lies)"
    assert code == 0 and border in printed, printed
    assert np.abs(read_exr(out) - vdm).max() < 1e-6


def test_folded_uvs_are_refused_with_the_reason(tmp_path, capsys):
    vdm = overhang_vdm(16)
    uvs = grid_uvs(16)
    uvs[:, 0] = np.where(uvs[:, 0] > 0.5, 1.5 - uvs[:, 0], uvs[:, 0])  # the right half folded back over
    mesh = tmp_path / "folded.ply"
    write_mesh(mesh, vdm_to_vertices(vdm), grid_faces(16), uvs)
    code, out = fit(tmp_path, mesh, 16, "--method", "bake")
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "folded" in err, err
    assert list(out.parent.iterdir()) == []


def test_overlapping_uvs_without_mirroring_are_found():
    rest, faces, uvs = edge_plane(5)
    doubled = np.concatenate([faces, faces[:4]])  # a second layer over one corner
    with pytest.raises(UVError, match="overlap"):
        bake(rest, doubled, uvs, 16)


def test_a_mesh_without_uvs_is_baked_through_a_computed_map_and_a_vdm_target_is_not_baked(tmp_path, capsys):
    vdm = overhang_vdm(16)
    write_mesh(tmp_path / "plain.ply", vdm_to_vertices(vdm), grid_faces(16))
    code, out = fit(tmp_path, tmp_path / "plain.ply", 16)
    printed = capsys.readouterr().out
    assert code == 0 and "baked through a computed parameterisation (exact; the mesh has no UVs); the map's " \
        "worst stretch" in printed, printed
    assert np.abs(read_exr(out) - vdm).max() < 1e-6
    write_exr(tmp_path / "target.exr", vdm)
    code, _ = fit(tmp_path, tmp_path / "target.exr", 8, "--method", "bake")
    err = capsys.readouterr().err
    assert code == 2 and "not a mesh with UVs" in err, err
