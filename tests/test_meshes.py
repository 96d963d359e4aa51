"""Mesh files, surface samples and point-to-surface distances."""
import numpy as np

from vdm_mitsuba.grid import grid_faces, rest_positions
from vdm_mitsuba.meshes import read_mesh, surface_distances, surface_points, write_ply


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
