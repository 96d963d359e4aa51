"""VDM convention, grid mesh and their round trip."""
import numpy as np

from vdm_mitsuba.grid import grid_faces, grid_uvs, rest_positions, vdm_to_vertices, vertices_to_vdm
from vdm_mitsuba.vdm import at_radius, pixel_positions, resample, sample, zero_border


def test_pixel_positions_follow_blender():
    xy = pixel_positions(4)
    # Row 0 is the +Y edge, column 0 the -X edge; pixel centres at (2j + 1)/W - 1 and 1 - (2i + 1)/H.
    assert np.allclose(xy[0, 0], [-0.75, 0.75])
    assert np.allclose(xy[3, 1], [-0.25, -0.75])


def test_grid_counts_and_orientation():
    faces = grid_faces(512)
    assert faces.shape == (522242, 3)
    v = rest_positions(5)
    tri = v[grid_faces(5).astype(int)]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (normals[:, 2] > 0).all(), "every triangle faces +Z"


def test_uvs_put_v_one_at_top_row():
    uv = grid_uvs(4).reshape(4, 4, 2)
    assert uv[0, 0, 1] > uv[-1, 0, 1] and uv[0, 0, 0] < uv[0, -1, 0]


def test_vdm_mesh_round_trip():
    vdm = np.random.default_rng(0).normal(size=(16, 16, 3)).astype(np.float32)
    assert np.allclose(vertices_to_vdm(vdm_to_vertices(vdm), 16), vdm, atol=1e-6)


def test_sample_at_pixel_centres_returns_pixels_and_extends_edges():
    vdm = np.random.default_rng(1).normal(size=(8, 8, 3)).astype(np.float32)
    assert np.allclose(sample(vdm, pixel_positions(8)), vdm, atol=1e-6)
    assert np.allclose(sample(vdm, np.array([[-1.0, 1.0]])), vdm[0, 0])  # corner: edge extended


def test_resample_is_identity_at_same_resolution_and_zero_border():
    vdm = np.ones((8, 8, 3), np.float32)
    assert resample(vdm, 8) is not vdm and np.array_equal(resample(vdm, 8), vdm)
    z = zero_border(vdm)
    assert z[0].sum() == z[-1].sum() == z[:, 0].sum() == z[:, -1].sum() == 0 and z[1:-1, 1:-1].min() == 1


def test_a_brush_held_at_twice_its_radius_is_half_as_large_and_zero_beyond_it():
    rng = np.random.default_rng(3)
    vdm = zero_border(rng.normal(size=(32, 32, 3)).astype(np.float32))
    assert np.allclose(at_radius(vdm, 1.0, 32), vdm)
    held = at_radius(vdm, 2.0, 64)  # the pixel centres of the inner half are vdm's own
    assert np.allclose(held[16:48, 16:48], vdm / 2, atol=1e-6)
    assert np.abs(held[:15]).max() == 0 and np.abs(held[:, 49:]).max() == 0
