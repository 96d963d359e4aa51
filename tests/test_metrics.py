"""Brush quality figures on meshes whose answers are known by construction."""
import numpy as np
import pytest

from vdm_mitsuba.grid import grid_faces, rest_positions, vdm_to_vertices
from vdm_mitsuba.initial import spike_vdm
from vdm_mitsuba.intersect import crossing_candidates
from vdm_mitsuba.metrics import (
    border_is_zero,
    displacement_range,
    flipped_faces,
    self_intersecting_faces,
    self_intersection_ratio,
)


def crossing(vertices, faces):
    return np.flatnonzero(self_intersecting_faces(np.asarray(vertices, float), np.asarray(faces)))


def test_two_crossing_triangles_both_count():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.3, 0.5], [0.8, -0.5, 0]]
    assert list(crossing(v, [[0, 1, 2], [3, 4, 5]])) == [0, 1]
    apart = np.array(v) + np.array([[0, 0, 0]] * 3 + [[0, 0, 2]] * 3)  # the second one lifted clear
    assert list(crossing(apart, [[0, 1, 2], [3, 4, 5]])) == []


@pytest.mark.parametrize("v, faces, expected", [
    # sharing an edge, folded to a near-zero dihedral angle: touching along the edge only
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.1, 0.1, 0.01]], [[0, 1, 2], [0, 1, 3]], []),
    # sharing a vertex, apart
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0.1], [0, -1, 0.2]], [[0, 1, 2], [0, 3, 4]], []),
    # sharing a vertex, the second passing through the first: a real intersection
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.6, 0.2, -0.5], [0.2, 0.6, 0.5]], [[0, 1, 2], [0, 3, 4]], [0, 1]),
])
def test_neighbours_count_only_when_they_really_cross(v, faces, expected):
    assert list(crossing(v, faces)) == expected


def test_plane_pierced_by_a_sheet_counts_the_faces_along_the_cut():
    """An 8x8 grid (98 faces) cut by a vertical quad (2 faces) in x = 0, y in [-0.2, 0.2].

    Grid column 3 spans x in [-0.125, 0.125], its diagonals (bottom-left to top-right) cross
    x = 0 at each row's middle: the cut meets both faces of the centre row (y in [-0.125, 0.125]),
    only the lower face of the row above and only the upper face of the row below; both faces
    of the quad cross z = 0. So 6 of 100 faces.
    """
    r = 8
    quad = np.array([[0, -0.2, -0.3], [0, 0.2, -0.3], [0, 0.2, 0.3], [0, -0.2, 0.3]])
    vertices = np.vstack([rest_positions(r), quad])
    faces = np.vstack([grid_faces(r), np.array([[0, 1, 2], [0, 2, 3]]) + r * r])
    upper, lower = 0, (r - 1) ** 2  # grid_faces: all upper triangles, then all lower ones
    centre, col = 3, 3
    expected = sorted([upper + centre * 7 + col, lower + centre * 7 + col, lower + (centre - 1) * 7 + col,
                       upper + (centre + 1) * 7 + col, 98, 99])
    assert list(crossing(vertices, faces)) == expected
    assert self_intersection_ratio(vertices, faces) == pytest.approx(6 / 100)


def test_a_spike_pushed_through_the_plane_from_below():
    """A thin tetrahedral spike, its own faces apart, poking up through one grid face only."""
    r = 8
    tip = np.array([[-0.09, 0.09, 0.2], [-0.1, 0.08, -0.3], [-0.08, 0.08, -0.3], [-0.09, 0.1, -0.3]])
    vertices = np.vstack([rest_positions(r), tip])
    faces = np.vstack([grid_faces(r), np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1]]) + r * r])
    # the point (-0.09, 0.09) lies in the upper face of the centre quad (3, 3); the three side
    # faces of the spike cross z = 0 there, its base (not a face) stays below
    assert list(crossing(vertices, faces)) == [3 * 7 + 3, 98, 99, 100]


def test_smooth_and_sharp_grids_have_none():
    r = 32
    assert self_intersection_ratio(rest_positions(r), grid_faces(r)) == 0
    # the spike's tip: neighbouring faces at steep angles, all sharing edges or vertices
    assert self_intersection_ratio(vdm_to_vertices(spike_vdm(r, height=3.0)), grid_faces(r)) == 0


def test_flipped_faces_face_against_plus_z():
    r = 8
    vertices, faces = rest_positions(r), grid_faces(r)
    assert not flipped_faces(vertices, faces).any()
    folded = vertices.copy()
    k = 3 * r + 3  # one inner vertex pushed past its right-hand neighbour: the faces between turn over
    folded[k, 0] += 1.5 * 2 / r
    flipped = flipped_faces(folded, faces)
    assert 0 < flipped.sum() < 6
    assert all(k in faces[f] for f in np.flatnonzero(flipped))
    assert flipped_faces(vertices * [1, -1, 1], faces).all()  # mirrored: every face turns over


def test_displacement_range_and_border():
    vdm = np.zeros((8, 8, 3), np.float32)
    vdm[3, 4] = [0.1, -0.2, 0.5]
    vdm[4, 4] = [-0.3, 0.0, 0.25]
    np.testing.assert_allclose(displacement_range(vdm), [[-0.3, 0.1], [-0.2, 0.0], [0.0, 0.5]], rtol=1e-6)
    assert border_is_zero(vdm)
    vdm[0, 5, 1] = 1e-7
    assert not border_is_zero(vdm)
    vdm[0, 5, 1] = 0
    vdm[3, -1, 2] = -1e-9
    assert not border_is_zero(vdm)


def test_self_intersection_tests_only_what_can_cross_and_finds_the_same_faces():
    """A lobe of compact support folded through itself: the faces flat on the plane beyond its
    footprint are left out of the test, and the faces found are those of the whole mesh's test."""
    import pymeshlab

    from vdm_mitsuba.vdm import pixel_positions, zero_border

    x, y = np.moveaxis(pixel_positions(96), -1, 0)
    weight = np.clip(1 - (x * x + y * y) / 0.36, 0, None) ** 2  # exactly 0 beyond 0.6 radii
    vdm = zero_border(np.stack([0.8 * weight * np.cos(6 * y), 0 * weight, 0.15 * np.sin(9 * x) * weight],
                               axis=-1).astype(np.float32))
    vertices, faces = vdm_to_vertices(vdm), grid_faces(96)
    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(vertices.astype(np.float64), faces.astype(np.int32)))
    meshes.compute_selection_by_self_intersections_per_face()
    whole = np.asarray(meshes.current_mesh().face_selection_array(), bool)
    assert whole.sum() > 100
    np.testing.assert_array_equal(self_intersecting_faces(vertices, faces), whole)
def _pymeshlab_crossing(vertices, faces) -> np.ndarray:
    """The oracle: PyMeshLab's own selection, what the paper measured with."""
    import pymeshlab

    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int32)))
    meshes.compute_selection_by_self_intersections_per_face()
    return np.asarray(meshes.current_mesh().face_selection_array(), bool)


def _meshes():
    """Meshes with and without self-intersections: brush grids (smooth, noisy, an overhang folded
    through the plane; the winding argument narrows these) and closed or loose ones (it cannot)."""
    import pyvista as pv

    rng = np.random.default_rng(0)
    noisy = {}
    for scale in (0.01, 0.03, 0.1):  # from a few crossing faces to nearly all
        vdm = rng.normal(scale=scale, size=(48, 48, 3)).astype(np.float32)
        vdm[[0, -1]] = vdm[:, [0, -1]] = 0
        noisy[f"noise {scale}"] = (vdm_to_vertices(spike_vdm(48) + vdm), grid_faces(48))
    x = np.linspace(-1, 1, 64)
    bump = np.exp(-(x[None, :] ** 2 + x[:, None] ** 2) / 0.05)
    fold = np.stack([0.6 * bump, 0 * bump, 0.3 * bump * np.sin(6 * x[None, :])], -1).astype(np.float32)
    sphere = pv.Icosphere(nsub=2)
    one = pv.Sphere(theta_resolution=16, phi_resolution=16)
    two = one.merge(one.translate((0.5, 0, 0), inplace=False), merge_points=False)
    dented = np.array(sphere.points)
    dented[0] *= -1.5  # a vertex pushed through the sphere and out of its other side
    return {"spike": (vdm_to_vertices(spike_vdm(48, height=2.0)), grid_faces(48)), **noisy,
            "fold": (vdm_to_vertices(fold), grid_faces(64)),
            "sphere": (np.array(sphere.points), sphere.faces.reshape(-1, 4)[:, 1:]),
            "dented sphere": (dented, sphere.faces.reshape(-1, 4)[:, 1:]),
            "two spheres": (np.array(two.points), two.faces.reshape(-1, 4)[:, 1:]),
            "soup": (rng.random((300, 3)), rng.integers(0, 300, (200, 3)))}


def test_the_same_faces_as_pymeshlab():
    """vdm_mitsuba.intersect against PyMeshLab itself, face by face, on meshes that have and have
    not self-intersections."""
    counts = {}
    for name, (vertices, faces) in _meshes().items():
        ours, theirs = self_intersecting_faces(vertices, faces), _pymeshlab_crossing(vertices, faces)
        assert np.array_equal(ours, theirs), (name, int(ours.sum()), int(theirs.sum()))
        counts[name] = int(theirs.sum())
    assert counts["spike"] == counts["sphere"] == 0
    assert 0 < counts["noise 0.01"] < counts["noise 0.03"] < counts["noise 0.1"] and counts["noise 0.1"] > 4000
    assert min(counts["fold"], counts["dented sphere"], counts["two spheres"], counts["soup"]) > 0
    narrowed = {name: crossing_candidates(np.asarray(v, np.float64), np.asarray(f, np.int64)).mean()
                for name, (v, f) in _meshes().items()}
    assert narrowed["noise 0.01"] < 0.2 and narrowed["fold"] < 0.2 and narrowed["spike"] == 0  # both paths tested
    assert narrowed["sphere"] == narrowed["soup"] == 1
