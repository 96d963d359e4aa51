"""Mesh files, surface samples and point-to-surface distances."""
import numpy as np
import pytest

from vdm_mitsuba.grid import grid_faces, grid_uvs, rest_positions
from vdm_mitsuba.meshes import (
    read_mesh,
    read_mesh_uvs,
    surface_distances,
    surface_points,
    symmetric_surface_distance,
    write_mesh,
    write_ply,
)


def test_ply_round_trip(tmp_path):
    v, f = rest_positions(6), grid_faces(6)
    v[:, 2] = np.linspace(0, 1, len(v))
    write_ply(tmp_path / "m.ply", v, f)
    back_v, back_f = read_mesh(tmp_path / "m.ply")
    assert np.allclose(back_v, v) and np.array_equal(back_f, f)


def test_surface_points_lie_on_the_surface_and_follow_area():
    # Two triangles: one of area 2, one of area 0.5, at different heights.
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [5, 5, 1], [6, 5, 1], [5, 6, 1]], np.float32)
    f = np.array([[0, 1, 2], [3, 4, 5]], np.uint32)
    points = surface_points(v, f, count=5000, seed=1)
    assert points.shape == (5006, 3) and np.array_equal(points[:6], v)
    assert surface_distances(points, v, f).max() < 1e-5
    on_big = (points[6:, 2] == 0).mean()
    assert abs(on_big - 0.8) < 0.03


def test_distance_to_a_plane():
    v, f = rest_positions(4), grid_faces(4)
    points = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, -0.5]])
    assert np.allclose(surface_distances(points, v, f), [0.3, 0.5])


@pytest.mark.parametrize("names", [("s", "t"), ("u", "v"), ("texture_u", "texture_v")])
def test_ply_uvs_are_read_under_each_common_name(tmp_path, names):
    header = ["ply", "format ascii 1.0", "element vertex 3", *(f"property float {n}" for n in ("x", "y", "z", *names)),
              "element face 1", "property list uchar int vertex_indices", "end_header"]
    (tmp_path / "t.ply").write_text("\n".join(header + ["0 0 0 0.1 0.2",
                                                        "1 0 0 0.9 0.2", "0 1 0 0.1 0.8", "3 0 1 2"]) + "\n")
    vertices, faces, uvs = read_mesh_uvs(tmp_path / "t.ply")
    assert np.allclose(uvs, [[0.1, 0.2], [0.9, 0.2], [0.1, 0.8]]) and np.array_equal(faces, [[0, 1, 2]])


def test_obj_uvs_follow_the_face_corners(tmp_path):
    """A vertex whose corners carry different ``vt`` comes back once per UV, at the same position."""
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.5\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nvt 0.6 0.4\n"
                                    "f 1/1 2/2 3/3\nf 2/5 4/4 3/3\n")
    vertices, faces, uvs = read_mesh_uvs(tmp_path / "t.obj")
    corners, corner_uvs = vertices[faces], uvs[faces]
    assert np.allclose(corners[1], [[1, 0, 0], [1, 1, 0.5], [0, 1, 0]])
    assert np.allclose(corner_uvs, [[[0, 0], [1, 0], [0, 1]], [[0.6, 0.4], [1, 1], [0, 1]]])


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_uvs_round_trip_and_plain_files_have_none(tmp_path, suffix):
    v, f, uv = rest_positions(5), grid_faces(5), grid_uvs(5)
    write_mesh(tmp_path / f"with{suffix}", v, f, uv)
    write_mesh(tmp_path / f"plain{suffix}", v, f)
    back_v, back_f, back_uv = read_mesh_uvs(tmp_path / f"with{suffix}")
    assert np.allclose(back_v[back_f], v[f]) and np.allclose(back_uv[back_f], uv[f])
    assert read_mesh_uvs(tmp_path / f"plain{suffix}")[2] is None


def test_glb_read_back_by_vtk_has_the_mesh_with_z_up_as_gltf_y_up(tmp_path):
    import pyvista as pv

    from vdm_mitsuba.grid import vdm_to_vertices
    from vdm_mitsuba.initial import spike_vdm
    from vdm_mitsuba.meshes import write_glb

    vertices, faces = vdm_to_vertices(spike_vdm(16)), grid_faces(16)
    write_glb(tmp_path / "b.glb", vertices, faces)
    read = pv.read(str(tmp_path / "b.glb"))
    mesh = read.combine().extract_surface(algorithm=None) if isinstance(read, pv.MultiBlock) else read
    assert mesh.n_points == len(vertices) and mesh.n_cells == len(faces)
    expected = np.stack([vertices[:, 0], vertices[:, 2], -vertices[:, 1]], axis=1)
    assert np.allclose(np.asarray(mesh.points), expected, atol=1e-6)
    assert np.array_equal(mesh.faces.reshape(-1, 4)[:, 1:], faces)


def test_the_surface_distance_of_empty_regions_is_zero_not_an_error():
    plane = (rest_positions(8), grid_faces(8))
    none = np.zeros(64, bool)
    assert symmetric_surface_distance(plane, plane, none, none) == {"mean": 0.0, "max": 0.0, "count": 0}


@pytest.mark.parametrize("name, text, why", [
    ("junk.ply", "this is not a ply file\n", "expected a readable PLY mesh (Could not open PLY file)"),
    ("cut.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\ngarbage\n",
     "expected a readable PLY mesh (the reader failed)"),
    ("short.obj", "v 0 0 0\nf 1 2 3\n", "a face uses vertex 3, but the file has 1 vertices"),
])
def test_a_bad_mesh_file_is_one_line_and_vtk_prints_nothing(tmp_path, capfd, caplog, name, text, why):
    """VTK's own reports (a log line, a dump of the failed request) stay out of the terminal."""
    from vdm_mitsuba.errors import InputError

    (tmp_path / name).write_text(text)
    with pytest.raises(InputError) as raised:
        read_mesh(tmp_path / name)
    assert str(raised.value) == f"{tmp_path / name}: {why}"
    assert capfd.readouterr() == ("", "") and caplog.records == []  # pyvista logs VTK's errors
