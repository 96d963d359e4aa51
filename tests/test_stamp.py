"""``stamp``: Blender's VDM dab over arrays, against a naive per-vertex oracle, and bad input.

tests/integration/test_blender.py checks the same function against real Blender.
"""
import numpy as np
import pytest
import shapes
from PIL import Image

from vdm_mitsuba.cli import main
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.exchange.meshes import read_mesh
from vdm_mitsuba.meshes import vertex_normals
from vdm_mitsuba.stamp import VIEWS, Dab, brush_frame, builtin_mesh, stamp


def leaning_bump():
    return shapes.leaning_bump(64, twist=-0.2, radius=0.5 ** 0.5)


def oracle_dab(vertices, vdm, center, radius, strength, x_axis, y_axis, normal):
    """One vertex at a time: Blender's bilinear lookup with clamped pixel coordinates, written out."""
    h, w = vdm.shape[:2]
    out = vertices.astype(np.float64).copy()
    for k, v in enumerate(vertices.astype(np.float64)):
        d = v - center
        if np.linalg.norm(d) >= radius:
            continue
        u, t = d @ x_axis / radius, d @ y_axis / radius
        col = min(max((u + 1) * w / 2 - 0.5, 0), w - 1)
        row = min(max((1 - t) * h / 2 - 0.5, 0), h - 1)
        c0, r0 = min(int(col), w - 2), min(int(row), h - 2)
        fc, fr = col - c0, row - r0
        rgb = ((1 - fr) * ((1 - fc) * vdm[r0, c0] + fc * vdm[r0, c0 + 1])
               + fr * ((1 - fc) * vdm[r0 + 1, c0] + fc * vdm[r0 + 1, c0 + 1]))
        out[k] += radius * strength ** 2 * (rgb[0] * x_axis + rgb[1] * y_axis + rgb[2] * normal)
    return out


def small_plane(n=41, half=1.5):
    c = np.linspace(-half, half, n)
    y, x = np.meshgrid(c[::-1], c, indexing="ij")
    from vdm_mitsuba.grid import grid_faces

    return np.stack([x, y, np.zeros_like(x)], axis=-1).reshape(-1, 3).astype(np.float32), grid_faces(n)


def test_dab_on_a_plane_matches_the_oracle():
    vertices, faces = small_plane()
    vdm = leaning_bump()
    dab = Dab((0.2, -0.1, 0.0), 0.9, 0.8)
    moved, frames = stamp(vertices, faces, vdm, [dab])
    np.testing.assert_allclose(frames[0], np.eye(3), atol=1e-12)  # top view, +Z surface: brush X = +X
    expected = oracle_dab(vertices, vdm, np.array(dab.location), 0.9, 0.8, *np.eye(3))
    np.testing.assert_allclose(moved, expected, atol=1e-6)
    still = np.linalg.norm(vertices - dab.location, axis=1) >= 0.9
    assert (moved[still] == vertices[still]).all() and not (moved[~still] == vertices[~still]).all()


def test_strength_is_squared_like_blenders_slider():
    vertices, faces = small_plane()
    full, _ = stamp(vertices, faces, leaning_bump(), [Dab((0, 0, 0), 1.0, 1.0)])
    half, _ = stamp(vertices, faces, leaning_bump(), [Dab((0, 0, 0), 1.0, 0.5)])
    np.testing.assert_allclose(half - vertices, (full - vertices) / 4, atol=1e-6)


def test_dab_follows_a_rotated_surface_and_view():
    """Rotating the mesh, the dab and the view together rotates the result: the frame comes from
    the surface normal and the view, nothing else."""
    vertices, faces = small_plane()
    q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    rotation = q * np.sign(np.linalg.det(q))
    center = np.array([0.2, -0.1, 0.0])
    flat, _ = stamp(vertices, faces, leaning_bump(), [Dab(tuple(center), 0.9)])
    right, up = (np.array(a, float) @ rotation.T for a in VIEWS["top"])
    turned, frames = stamp(vertices @ rotation.T, faces, leaning_bump(),
                           [Dab(tuple(rotation @ center), 0.9)], (right, up))
    np.testing.assert_allclose(turned, flat @ rotation.T, atol=1e-5)
    np.testing.assert_allclose(frames[0], rotation.T, atol=1e-9)


def test_angle_turns_the_brush_counter_clockwise():
    frame = brush_frame(np.array([0.0, 0.0, 1.0]), *VIEWS["top"], angle=np.pi / 2)
    np.testing.assert_allclose(frame, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_view_parallel_to_the_normal_is_refused():
    with pytest.raises(InputError) as raised:
        brush_frame(np.array([1.0, 0.0, 0.0]), *VIEWS["top"])
    assert str(raised.value) == ("the view's screen direction is parallel to the surface normal at the dab; "
                                 "pick another view (view='right' or view='front')")


def test_vertex_normals_of_a_sphere_are_radial():
    vertices, faces = builtin_mesh("sphere")
    for angle_weighted in (True, False):
        normals = vertex_normals(vertices, faces, angle_weighted)
        radial = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
        assert np.einsum("ij,ij->i", normals, radial).min() > 0.9999


def test_sphere_dab_pushes_out_along_the_normal():
    vertices, faces = builtin_mesh("sphere")
    vdm = np.zeros((64, 64, 3), np.float32)
    vdm[..., 2] = 0.5
    vdm[0], vdm[-1], vdm[:, 0], vdm[:, -1] = 0, 0, 0, 0
    moved, frames = stamp(vertices, faces, vdm, [Dab((0.0, 0.0, 1.0), 0.3)])
    np.testing.assert_allclose(frames[0][2], [0, 0, 1], atol=1e-6)
    top = np.argmax(vertices[:, 2])
    assert moved[top, 2] == pytest.approx(1 + 0.15, abs=1e-5)


def test_bad_dabs_are_refused():
    vertices, faces = small_plane()
    with pytest.raises(InputError) as raised:
        stamp(vertices, faces, leaning_bump(), [Dab((0, 0, 0), 0.0)])
    assert (str(raised.value), raised.value.keyword) == (
        "radius = 0: expected a positive radius in mesh units", "radius")
    with pytest.raises(InputError) as raised:
        stamp(vertices, faces, leaning_bump(), [Dab((5, 5, 0), 1.0)])
    assert (str(raised.value), raised.value.keyword) == (
        "at 5 5 0: no vertex within the radius 1; expected a point on the mesh", "at")
    with pytest.raises(InputError, match="expected a mesh with faces"):
        stamp(vertices, faces[:0], leaning_bump(), [Dab((0, 0, 0), 1.0)])


@pytest.fixture
def brush(tmp_path):
    write_exr(tmp_path / "brush.exr", leaning_bump())
    return tmp_path / "brush.exr"


def test_cli_stamps_the_plane_with_two_dabs_and_a_preview(tmp_path, brush):
    code = main(["stamp", str(brush), "--on", "plane", "--at", "-0.5", "0", "0", "--at", "0.5", "0", "0",
                 "--radius", "0.5", "--out", str(tmp_path / "out.obj"), "--png", str(tmp_path / "out.png")])
    assert code == 0
    vertices, _ = read_mesh(tmp_path / "out.obj")
    plane, _ = builtin_mesh("plane")
    assert len(vertices) == len(plane) and vertices[:, 2].max() > 0.2
    assert Image.open(tmp_path / "out.png").size == (768, 768)


def assert_refused(capsys, code, tmp_path, *words):
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, err
    assert not (tmp_path / "out.ply").exists()


@pytest.mark.parametrize("extra,words", [
    (["--on", "plane", "--at", "0", "0", "0", "--radius", "0"], ["--radius 0", "positive"]),
    (["--on", "plane", "--at", "3", "3", "1", "--radius", "0.5"], ["--at 3 3 1", "no vertex within the radius"]),
    (["--on", "plane", "--at", "0", "0", "0", "--radius", "1", "--view", "side"], ["--view 'side'"]),
    (["--on", "missing.ply", "--at", "0", "0", "0", "--radius", "1"], ["missing.ply", "no such file"]),
    (["--on", "plane", "--at", "0", "0", "0", "--radius", "1", "--in-axes", "x"], ["--in-axes 'x'"]),
])
def test_cli_bad_input(tmp_path, capsys, brush, extra, words):
    code = main(["stamp", str(brush), *extra, "--out", str(tmp_path / "out.ply")])
    assert_refused(capsys, code, tmp_path, *words)


def test_cli_mesh_without_faces_is_refused(tmp_path, capsys, brush):
    (tmp_path / "points.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                         "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    code = main(["stamp", str(brush), "--on", str(tmp_path / "points.ply"), "--at", "0", "0", "0", "--radius", "1",
                 "--out", str(tmp_path / "out.ply")])
    assert_refused(capsys, code, tmp_path, "points.ply", "faces")


def test_stamp_takes_every_view_pick_takes(tmp_path, brush):
    """A named view, its screen axes as RX,RY,RZ,UX,UY,UZ or as a pair, and the named view of a
    Y-up mesh turned by --up-axis Y: the same dab; 'auto' and axes that are not square refused."""
    from vdm_mitsuba.brush import Brush

    exr, brush = brush, Brush.load(brush)
    named = brush.stamp(on="sphere", at=[(0.0, 1.0, 0.0)], radius=0.5, view="front")[0]
    right, up = VIEWS["front"]
    given = brush.stamp(on="sphere", at=[(0.0, 1.0, 0.0)], radius=0.5, view=",".join(map(str, [*right, *up])))[0]
    pair = brush.stamp(on="sphere", at=[(0.0, 1.0, 0.0)], radius=0.5, view=(right, up))[0]
    np.testing.assert_array_equal(given, named)
    np.testing.assert_array_equal(pair, named)
    vertices, faces = builtin_mesh("sphere")
    y_up = brush.stamp(on=(vertices[:, [0, 2, 1]] * [1, 1, -1], faces), at=[(0.0, 0.0, -1.0)], radius=0.5,
                       view="front", up_axis="Y")[0]  # Blender's OBJ axes: (x, y, z) -> (x, z, -y)
    np.testing.assert_allclose(y_up, named[:, [0, 2, 1]] * [1, 1, -1], atol=1e-6)
    for view in ("auto", "1,0,0,1,0,0"):
        with pytest.raises(InputError, match=f"view = '{view}': expected top, bottom"):
            brush.stamp(on="sphere", at=[(0.0, 1.0, 0.0)], radius=0.5, view=view)
    assert main(["stamp", str(exr), "--on", "sphere", "--at", "0", "1", "0", "--radius", "0.5", "--view",
                 ",".join(map(str, [*right, *up])), "--out", str(tmp_path / "s.ply")]) == 0
