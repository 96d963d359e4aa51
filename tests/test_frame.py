"""Reading a sculpt's frame from its boundary ring, and the refusals when there is none to read."""
import numpy as np
import pytest

from vdm_mitsuba.axes import UP_AXES, rotation
from vdm_mitsuba.cli import build_parser, command_parsers, main
from vdm_mitsuba.errors import InputError, flag_names
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.exchange.meshes import write_mesh
from vdm_mitsuba.fitting.frame import read_frame
from vdm_mitsuba.fitting.targets import target_from_arrays
from vdm_mitsuba.grid import grid_faces


def sculpted_plane(count=17):
    """A count x count grid from edge to edge of [-1, 1]^2, a lobe leaning towards +X and -Y
    sculpted on it (border at rest), in brush space."""
    k = np.linspace(-1, 1, count)
    y, x = np.meshgrid(k[::-1], k, indexing="ij")
    lobe = np.exp(-(x * x + y * y) / 0.2) * (1 - np.maximum(np.abs(x), np.abs(y)) ** 8)
    moved = np.stack([x + 0.3 * lobe, y - 0.1 * lobe, 0.5 * lobe], axis=-1).reshape(-1, 3)
    return moved, grid_faces(count).astype(np.int64)


def exported(vertices, up, scale=0.1, at=(3.0, 1.0, 2.0)):
    """The brush-space mesh as an exporter writes it with ``up`` as its up axis, scaled and moved."""
    return (vertices @ rotation(up)) * scale + at  # rotation(up) takes the file's axes to brush space


@pytest.mark.parametrize("up", UP_AXES[1:])
def test_every_up_axis_and_placement_is_read_back_into_brush_space(up):
    vertices, faces = sculpted_plane()
    r = rotation(up)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1)
    frame = read_frame("m.ply", exported(vertices, up), faces)
    assert frame.up == up and not frame.as_is
    assert np.abs(frame.to_brush(exported(vertices, up)) - vertices).max() < 1e-6


def test_the_y_up_rotation_undoes_blenders_obj_export():
    # Blender's OBJ exporter writes Blender's (x, y, z) as (x, z, -y) (SPEC section 6)
    assert np.array_equal(rotation("Y") @ [1.0, 3.0, -2.0], [1.0, 2.0, 3.0])


def test_a_brush_space_mesh_is_used_as_it_is_and_says_so():
    vertices, faces = sculpted_plane()
    frame = read_frame("m.ply", vertices * 0.95, faces)
    assert frame.as_is and frame.to_brush(vertices) is vertices
    assert frame.line == "Z-up mesh in brush space (1.9 radii wide, centred on the origin): read as it is"
    shrunk = read_frame("m.ply", vertices * 0.5, faces)
    assert not shrunk.as_is and shrunk.line == ("Z-up mesh, 1 units wide at (0, 0, 0): read into brush space as "
                                                "X = x, Y = y, Z = z, 1 radius = 0.5 units")


def test_a_named_up_axis_wins_and_a_brush_frame_keeps_the_file():
    vertices, faces = sculpted_plane()
    flipped = exported(vertices, "NEGATIVE_Y", 1, (0, 0, 0))
    line = read_frame("m.ply", flipped, faces, "NEGATIVE_Y").line
    assert line.startswith("-Y-up mesh (up_axis='NEGATIVE_Y'), 2 units wide")
    fit_flags = flag_names(command_parsers(build_parser())["fit"])
    assert line.worded(fit_flags).startswith("-Y-up mesh (--up-axis NEGATIVE_Y), 2 units wide")  # as fit prints it
    from vdm_mitsuba.config import FitConfig

    kept = target_from_arrays((vertices, faces), "m", FitConfig(mesh_frame="brush"))
    assert kept.vertices.tolist() == vertices.astype(np.float32).tolist()
    assert kept.frame.line == "read as brush space, as it is (mesh_frame='brush')"  # fit prints --mesh-frame brush
    turned = target_from_arrays((exported(vertices, "Y", 1, (0, 0, 0)), faces), "m",
                                FitConfig(mesh_frame="brush", up_axis="Y"))
    assert np.abs(turned.vertices - vertices).max() < 1e-6
    assert turned.frame.line == "read as brush space turned from Y up (mesh_frame='brush' up_axis='Y')"
    assert turned.frame.line.worded(fit_flags) == \
        "read as brush space turned from Y up (--mesh-frame brush --up-axis Y)"


def refused(tmp_path, capsys, name, vertices, faces, *flags):
    """The one-line error of ``fit`` on this mesh, its path written MESH; asserts that nothing was written."""
    mesh = tmp_path / name
    write_mesh(mesh, vertices, faces)
    out = tmp_path / "out"
    out.mkdir()
    code = main(["fit", str(mesh), "--out", str(out / "b.exr"), "--resolution", "16", "--iterations", "1", "--quiet",
                 *flags])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert list(out.iterdir()) == []
    return err.strip().removeprefix("vdm-mitsuba fit: error: ").replace(str(mesh), "MESH")


def test_a_closed_mesh_is_refused(tmp_path, capsys):
    import pyvista as pv

    box = pv.Cube().triangulate()
    assert refused(tmp_path, capsys, "box.ply", box.points, box.faces.reshape(-1, 4)[:, 1:]) == (
        "MESH: a closed mesh (no boundary), so no sculpted plane to read the brush's frame from; expected a displaced "
        "plane with its border at rest, or --mesh-frame brush for a mesh already in brush space")


def test_a_displaced_border_is_refused_with_how_far_from_flat(tmp_path, capsys):
    vertices, faces = sculpted_plane()
    vertices[0, 2] = 0.04  # a corner of the border lifted
    assert refused(tmp_path, capsys, "lifted.ply", exported(vertices, "Y"), faces) == (
        "MESH: its border is displaced up to 0.04 radii off the plane of its boundary ring (Y up); expected the border "
        "at rest, within 0.001 radii (a brush is zero at its edge)")


def test_a_tilted_plane_is_refused(tmp_path, capsys):
    vertices, faces = sculpted_plane()
    turn = np.radians(20)
    tilted = vertices @ np.array([[1, 0, 0], [0, np.cos(turn), -np.sin(turn)], [0, np.sin(turn), np.cos(turn)]]).T
    assert refused(tmp_path, capsys, "tilted.ply", tilted, faces) == (
        "MESH: its boundary ring lies in a plane tilted 20 degrees from the Z axis; expected a sculpt on a plane "
        "facing along X, Y or Z (clear the object's rotation before exporting)")


def test_a_hole_is_optimised_with_the_reason_and_refused_a_computed_map(tmp_path, capsys):
    vertices, faces = sculpted_plane()
    holed = faces[~(faces == 5 * 17 + 4).any(axis=1)]  # the triangles around one vertex, off the lobe
    assert refused(tmp_path, capsys, "holed.ply", vertices, holed, "--method", "parameterise") == (
        "--method parameterise: MESH: the mesh has 2 boundary loops (a hole in the plane)")
    mesh = tmp_path / "holed.ply"
    code = main(["fit", str(mesh), "--out", str(tmp_path / "b.exr"), "--resolution", "16", "--iterations", "1",
                 "--render-res", "16", "--views", "1", "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0 and "optimised: no exact bake, the mesh has no UVs; the mesh has 2 boundary loops (a hole in " \
        "the plane); wrote" in printed, printed
    assert read_exr(tmp_path / "b.exr").shape == (16, 16, 3)


def test_the_api_names_the_mesh_frame_keyword():
    import pyvista as pv

    box = pv.Cube().triangulate()
    with pytest.raises(InputError) as raised:
        read_frame("box.ply", np.asarray(box.points), box.faces.reshape(-1, 4)[:, 1:])
    assert str(raised.value) == (
        "box.ply: a closed mesh (no boundary), so no sculpted plane to read the brush's frame from; expected a "
        "displaced plane with its border at rest, or mesh_frame='brush' for a mesh already in brush space")
