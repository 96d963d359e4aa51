"""The computed map of a sculpted plane: bijective, and baked exactly through."""
import numpy as np
import pytest

from vdm_mitsuba.exchange.meshes import read_mesh_file
from vdm_mitsuba.fitting.bake import bake
from vdm_mitsuba.fitting.mapping import disk_problem, harmonic_uvs, worst_stretch
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import surface_distances, triangle_edges, weld
from vdm_mitsuba.vdm import pixel_positions, zero_border


def lobe_vdm(resolution):
    """A lobe leaning 0.35 radii over towards +X, 0.7 high: its far side overhangs."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    g = np.exp(-((x + 0.2) ** 2 + y * y) / 0.3 ** 2)
    return zero_border(np.stack([0.35 * g * g, 0.05 * g * y, 0.7 * g], axis=-1).astype(np.float32))


def flipped(uvs, faces):
    import igl

    return len(igl.flipped_triangles(np.asarray(uvs, np.float64), np.asarray(faces, np.int64)))


def test_a_quad_sculpt_maps_back_to_its_rest_and_bakes_its_vdm_at_the_vertices(tmp_path):
    """A grid of quads sculpted into a known VDM, as Blender writes it (VTK splits each quad by its
    shape): the map holds no flipped triangle, and the bake at the grid's resolution, whose pixel
    centres are the vertices' rest positions, is the VDM."""
    vdm = lobe_vdm(24)
    vertices = vdm_to_vertices(vdm)
    k = np.arange(24 * 24).reshape(24, 24) + 1  # OBJ counts from 1
    quads = np.stack([k[:-1, :-1], k[1:, :-1], k[1:, 1:], k[:-1, 1:]], axis=-1).reshape(-1, 4)
    mesh = tmp_path / "quads.obj"
    mesh.write_text("".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in vertices)
                    + "".join(f"f {a} {b} {c} {d}\n" for a, b, c, d in quads))
    read = read_mesh_file(mesh)
    assert disk_problem(read.vertices, read.faces) is None
    uvs = harmonic_uvs(read.vertices, read.faces, read.edges)
    assert flipped(uvs, read.faces) == 0
    assert np.abs(bake(read.vertices, read.faces, uvs, 24) - vdm).max() < 1e-5
    # over the triangles' sides the split's diagonals pull the map off the rest positions
    bent = harmonic_uvs(read.vertices, read.faces, triangle_edges(read.faces))
    assert np.abs(bake(read.vertices, read.faces, bent, 24) - vdm).max() > 1e-3


def remeshed(resolution=96, count=3000, seed=0):
    """The lobe on an irregular triangulation (a remeshed sculpt): random rest points, Delaunay."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    edge = np.linspace(-1, 1, 41)
    ring = np.unique(np.concatenate([np.stack([edge, np.full(41, s)], 1) for s in (-1, 1)]
                                    + [np.stack([np.full(41, s), edge], 1) for s in (-1, 1)]), axis=0)
    rest = np.concatenate([ring, rng.uniform(-0.97, 0.97, (count, 2))])
    faces = Delaunay(rest).simplices
    x, y = rest.T
    g = np.exp(-((x + 0.2) ** 2 + y * y) / 0.3 ** 2) * (np.abs(rest).max(axis=1) < 1)
    return np.stack([x + 0.35 * g * g, y + 0.05 * g * y, 0.7 * g], axis=1), faces


def test_the_map_of_an_irregular_sculpt_is_bijective_and_its_bake_lies_on_the_mesh():
    vertices, faces = remeshed()
    uvs = harmonic_uvs(vertices, faces, triangle_edges(faces))
    assert flipped(uvs, faces) == 0
    ring = np.abs(vertices[:, :2]).max(axis=1) == 1
    assert ring.sum() == 160 and np.allclose(uvs[ring], (vertices[ring, :2] + 1) / 2)  # the ring where it rests
    baked = bake(vertices, faces, uvs, 64)
    points = (np.concatenate([pixel_positions(64), np.zeros((64, 64, 1))], axis=-1) + baked).reshape(-1, 3)
    assert surface_distances(points, vertices, faces).max() < 1e-6  # every pixel a point of the mesh
    assert baked[..., 0].max() > 0.2  # and the overhang is there


def test_worst_stretch_is_one_at_rest_and_the_stretch_of_a_pulled_plane():
    vdm = 0 * lobe_vdm(8)
    vertices, faces = vdm_to_vertices(vdm), grid_faces(8)
    uvs = (vertices[:, :2] + 1) / 2
    assert worst_stretch(vertices, faces, uvs) == pytest.approx(1)
    assert worst_stretch(vertices * [2.5, 1, 1], faces, uvs) == pytest.approx(2.5)


def test_disk_problem_names_what_is_not_a_sculpted_plane():
    vertices, faces = vdm_to_vertices(lobe_vdm(8)), grid_faces(8).astype(np.int64)
    assert disk_problem(vertices, faces) is None
    two = np.concatenate([faces, faces + 64])
    assert disk_problem(np.concatenate([vertices, vertices + [3, 0, 0]]), two) == "the mesh has 2 separate parts"
    fins = np.concatenate([faces, [[0, 1, 64], [1, 0, 65]]])  # two more triangles on a border edge
    assert disk_problem(np.concatenate([vertices, [[0, 0, 1], [0, 0, -1]]]), fins) == \
        "the mesh is not manifold (an edge is shared by more than two triangles)"
    assert disk_problem(vertices, faces[~(faces == 27).any(axis=1)]) == \
        "the mesh has 2 boundary loops (a hole in the plane)"
    raised = vertices.copy()
    raised[0, 2] = 0.01
    assert disk_problem(raised, faces) == "its border is displaced up to 0.01 radii off the z = 0 plane"
    import pyvista as pv

    box = pv.Cube().triangulate()
    welded, closed, _ = weld(box.points, box.faces.reshape(-1, 4)[:, 1:])
    assert disk_problem(welded, closed) == "the mesh is closed (no boundary loop)"


def test_untangle_unfolds_a_tangled_map_and_leaves_the_rest_where_it_was():
    """A grid's map with inner vertices thrown across their neighbours (folds, as a pull or a held
    vertex can make): untangled, no triangle folds, the held ring stays exactly, and the vertices
    far from the folds keep their places; a map with nothing folded is given back as it is."""
    from vdm_mitsuba.fitting.bake import signed_areas
    from vdm_mitsuba.fitting.mapping import untangle

    count = 21
    axis = np.linspace(-1, 1, count)
    y, x = np.meshgrid(axis[::-1], axis, indexing="ij")
    plane = np.stack([x, y], axis=-1).reshape(-1, 2)
    faces = grid_faces(count)
    edges = triangle_edges(faces)
    held = (np.abs(plane) > 0.99).any(axis=1)
    assert (untangle(plane, faces, edges, held) == plane).all()
    tangled = plane.copy()
    thrown = [5 * count + 5, 5 * count + 6, 15 * count + 14]
    tangled[thrown] += [[0.25, -0.2], [-0.3, 0.1], [0.0, 0.35]]
    assert (signed_areas(tangled[faces]) <= 0).sum() > 3
    fixed = untangle(tangled, faces, edges, held)
    assert (signed_areas(fixed[faces]) > 0).all()
    assert (fixed[held] == plane[held]).all()
    far = np.min(np.linalg.norm(plane[:, None] - plane[thrown][None], axis=-1), axis=1) > 0.9
    assert far.sum() > 50 and (fixed[far] == tangled[far]).all()
