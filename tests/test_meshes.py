"""Mesh files, surface samples and point-to-surface distances."""
import numpy as np
import pytest

from vdm_mitsuba.exchange.meshes import read_mesh, read_mesh_uvs, write_mesh, write_ply
from vdm_mitsuba.grid import grid_faces, grid_uvs, rest_positions
from vdm_mitsuba.meshes import surface_distances, surface_points, symmetric_surface_distance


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

    from vdm_mitsuba.exchange.meshes import write_glb
    from vdm_mitsuba.grid import vdm_to_vertices
    from vdm_mitsuba.initial import spike_vdm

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


def _binary_ply(counts: bytes, vertices: int = 4) -> bytes:
    """A binary PLY of ``vertices`` vertices and 2 faces whose body after the vertices is ``counts``."""
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\nproperty float x\n"
              "property float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\n"
              "end_header\n").encode()
    return header + np.zeros((vertices, 3), "<f4").tobytes() + counts


def _face(*corners) -> bytes:
    return bytes([len(corners)]) + np.array(corners, "<i4").tobytes()


ASCII = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n"


@pytest.mark.parametrize("name, data, why", [
    ("junk.ply", b"this is not a ply file\n",
     "expected a PLY file (it starts with 'ply' and has an 'end_header' line)"),
    ("cut.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n0.5\n",
     "the file ends after 1 of its 3 vertex lines"),
    ("words.ply", (ASCII + "3 0 one 2\n").encode(),
     "face line 1 '3 0 one 2': expected vertex_indices as its header says"),
    ("ascii_range.ply", (ASCII + "3 0 1 99999\n").encode(), "a face uses vertex 99999, but the file has 3 vertices "
                                                              "(numbered from 0)"),
    # each of these made VTK's PLY reader stop the process (a segmentation fault)
    ("cut_vertices.ply", _binary_ply(b"", vertices=100)[:-600], "the file ends inside its 100 vertex records (cut "
                                                                 "short, or a list longer than its data)"),
    ("long_list.ply", _binary_ply(bytes([255]) + bytes(12) + _face(0, 1, 2)),
     "the file ends inside its 2 face records (cut short, or a list longer than its data)"),
    ("cut_faces.ply", _binary_ply(_face(0, 1, 2)), "the file ends inside its 2 face records (cut short, or a list "
                                                    "longer than its data)"),
    ("range.ply", _binary_ply(_face(0, 1, 99999) + _face(0, -5, 2)), "a face uses vertex -5, but the file has 4 "
                                                                      "vertices (numbered from 0)"),
    ("short.obj", b"v 0 0 0\nf 1 2 3\n", "line 2: a face uses vertex 2, but the file has 1 (v lines, numbered from 1)"),
    # VTK's OBJ reader writes past its arrays on these (malloc(): invalid size): a v line lost to corruption
    ("lost_line.obj", (OBJ + "+\xb8Vv 1 1 0\nf 1 2 3\nf 2 4 3\n").encode("latin-1"),
     "line 7: a face uses vertex 4, but the file has 3 (v lines, numbered from 1)"),
    ("uv.obj", (OBJ + "f 1/1 2/5 3/1\n").encode(), "line 5: a face uses texture coordinate 5, but the file has 1 "
                                                    "(vt lines, numbered from 1)"),
    ("normal.obj", (OBJ + "f 1//1 2//1 3//1\n").encode(), "line 5: a face uses normal 1, but the file has 0 (vn lines, "
                                                            "numbered from 1)"),
    ("relative.obj", (OBJ + "f 1 2 -1\n").encode(), "line 5: a face uses vertex -1, but the file has 3 (v lines, "
                                                      "numbered from 1)"),
    ("corner.obj", (OBJ + "f 1 2 x3\n").encode(),
     "line 5: face corner 'x3': expected v, v/vt, v//vn or v/vt/vn numbers"),
])
def test_a_bad_mesh_file_is_one_line_and_vtk_prints_nothing(tmp_path, capfd, caplog, name, data, why):
    """VTK's own reports (a log line, a dump of the failed request) stay out of the terminal, and
    nothing the readers would crash on reaches them."""
    from vdm_mitsuba.errors import InputError

    (tmp_path / name).write_bytes(data)
    with pytest.raises(InputError) as raised:
        read_mesh(tmp_path / name)
    assert str(raised.value) == f"{tmp_path / name}: {why}"
    assert capfd.readouterr() == ("", "") and caplog.records == []  # pyvista logs VTK's errors


@pytest.mark.parametrize("binary", [True, False])
def test_ply_files_read_as_vtk_reads_them(tmp_path, binary):
    """vdm_mitsuba.exchange.ply against VTK's own PLY reader (the oracle on valid files): triangles, quads
    and a mix of both, with UVs, each vertex, polygon and UV the same."""
    import pyvista as pv

    from vdm_mitsuba.exchange.meshes import ply_polydata
    from vdm_mitsuba.exchange.ply import read_ply

    quads = pv.Plane(i_resolution=6, j_resolution=4)
    meshes = {"triangles": quads.triangulate(), "quads": quads,
              "mixed": quads.triangulate().merge(pv.Plane(center=(3, 0, 0), i_resolution=3, j_resolution=2))}
    for name, mesh in meshes.items():
        mesh.points[:, 2] = np.sin(mesh.points[:, 0] * 3)  # not flat, so no axis is constant
        mesh.active_texture_coordinates = mesh.points[:, :2] / 4 + 0.5
        mesh.save(str(tmp_path / f"{name}.ply"), binary=binary)
        ours, theirs = ply_polydata(read_ply(tmp_path / f"{name}.ply")), pv.read(str(tmp_path / f"{name}.ply"))
        assert np.array_equal(ours.points, theirs.points) and np.array_equal(ours.faces, theirs.faces), name
        assert np.array_equal(ours.active_texture_coordinates, theirs.active_texture_coordinates), name
        assert theirs.active_texture_coordinates is not None and theirs.n_cells > 0


def test_ply_triangles_and_quads_split_as_vtk_splits_them(tmp_path):
    """A PLY of triangles and quads is read without VTK (Blender's Python has none): the same
    triangles, polygon numbers and sides as VTK's reading of it (the oracle), on quads of every
    shape, squares (a tie between the diagonals) included."""
    import pyvista as pv

    from vdm_mitsuba.exchange.meshes import ply_mesh_file, ply_polydata
    from vdm_mitsuba.exchange.ply import read_ply
    from vdm_mitsuba.meshes import polygon_edges

    rng = np.random.default_rng(3)
    plane = pv.Plane(i_resolution=9, j_resolution=7)
    plane.points[:, :2] += rng.uniform(-0.04, 0.04, (plane.n_points, 2)) * (rng.random((plane.n_points, 1)) < 0.6)
    plane.points[:, 2] = rng.uniform(0, 0.2, plane.n_points) * (rng.random(plane.n_points) < 0.5)
    squares = pv.Plane(center=(0, 3, 0), i_resolution=4, j_resolution=4)
    mixed = plane.merge(pv.Plane(center=(3, 0, 0), i_resolution=3, j_resolution=2).triangulate()).merge(squares)
    mixed.save(str(tmp_path / "mixed.ply"), binary=True)
    ply = read_ply(tmp_path / "mixed.ply")
    ours = ply_mesh_file(tmp_path / "mixed.ply", ply)
    vtk = ply_polydata(ply)
    assert np.array_equal(ours.edges, polygon_edges(vtk))
    vtk.cell_data["polygon"] = np.arange(vtk.n_cells)
    split = vtk.triangulate()
    assert np.array_equal(ours.faces, split.faces.reshape(-1, 4)[:, 1:])
    assert np.array_equal(ours.polygons, split.cell_data["polygon"])
    assert (ply.sizes == 4).sum() > 50 and (ply.sizes == 3).sum() > 0
