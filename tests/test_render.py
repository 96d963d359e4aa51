"""The Mitsuba normal renderer: encoding, shape, and gradient against finite differences."""
import math

import numpy as np
import torch

from vdm_mitsuba.config import RenderConfig
from vdm_mitsuba.grid import grid_faces, rest_positions
from vdm_mitsuba.render import BACKGROUND, Camera, NormalRenderer, sample_cameras


def test_flat_plane_encodes_up_normal_over_grey():
    renderer = NormalRenderer(grid_faces(8), 64, 32, 2)
    images = renderer.render(torch.from_numpy(rest_positions(8)), [Camera(1.2, 0.3), Camera(0.4, 2.0)])
    assert images.shape == (2, 32, 32, 3)
    flat = images.reshape(-1, 3)
    hit = (flat - BACKGROUND).abs().sum(1) > 1e-6
    assert 0.1 < hit.float().mean() < 0.95
    assert torch.allclose(flat[hit], torch.tensor([0.5, 0.5, 1.0]), atol=1e-5)


def test_cameras_are_seeded_and_in_range():
    a = sample_cameras(np.random.default_rng(3), 50)
    b = sample_cameras(np.random.default_rng(3), 50)
    assert a == b
    assert all(math.radians(10) <= c.elevation <= math.pi / 3 and 0 <= c.azimuth < 2 * math.pi for c in a)
    assert RenderConfig().elevation == (math.radians(10), math.radians(60)), "the release's range"
    assert all(np.isclose(np.linalg.norm(c.origin), 2.8) for c in a)


def face_ids(vertices, faces, cameras, resolution, seed):
    """(N, R, R) index of the triangle each pixel sees (-1 for background), from Mitsuba's
    prim_index, with the same batch sensor and sampler seed as NormalRenderer."""
    from vdm_mitsuba.backend import mitsuba

    mi = mitsuba()
    mesh = mi.Mesh("m", len(vertices), len(faces), has_vertex_normals=False)
    p = mi.traverse(mesh)
    p["vertex_positions"], p["faces"] = mi.Float(vertices.ravel()), mi.UInt32(faces.ravel())
    p.update()
    sensor = {"type": "batch", "sampler": {"type": "independent", "sample_count": 1},
              "film": {"type": "hdrfilm", "width": len(cameras) * resolution, "height": resolution,
                       "rfilter": {"type": "box"}}}
    for k, cam in enumerate(cameras):
        sensor[f"view{k}"] = {"type": "perspective", "fov": cam.fov, "fov_axis": "x", "to_world":
                              mi.ScalarTransform4f().look_at(origin=cam.origin, target=[0, 0, 0], up=[0, 0, 1])}
    scene = mi.load_dict({"type": "scene", "integrator": {"type": "aov", "aovs": "pi:prim_index,d:depth"},
                          "m": mesh, "sensor": sensor})
    image = np.array(mi.render(scene, seed=seed, spp=1))
    ids = np.where(image[..., 1] > 0, image[..., 0].round(), -1).astype(int)
    return ids.reshape(resolution, len(cameras), resolution).transpose(1, 0, 2)


def test_gradient_matches_central_differences():
    """Mitsuba's aov gradient moves face normals, not the edges between faces (no silhouette
    terms, SPEC section 4). The oracle is the same image with each pixel's face held fixed:
    colour (n_f + 1) / 2, differentiated by central differences."""
    resolution, pixels = 10, 40
    x, y, _ = rest_positions(resolution).T
    vertices = rest_positions(resolution)
    vertices[:, 2] = 0.3 * np.exp(-(x * x + y * y) / 0.2)
    faces = grid_faces(resolution)
    renderer = NormalRenderer(faces, len(vertices), pixels, 2)
    cameras = [Camera(1.2, 0.4), Camera(0.9, 2.5)]
    ids = face_ids(vertices, faces, cameras, pixels, seed=7)
    weights = np.random.default_rng(0).uniform(size=(2, pixels, pixels, 3))

    def oracle(v):
        tri = v[faces.astype(int)]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        hit = ids >= 0
        return (weights[hit] * (n[ids[hit]] + 1) / 2).sum()

    v = torch.from_numpy(vertices.copy()).requires_grad_(True)
    image = renderer.render(v, cameras, seed=7)
    hit = ids >= 0
    assert hit.mean() > 0.3
    np.testing.assert_allclose(image.detach().numpy()[hit], oracle_colours(vertices, faces, ids), atol=1e-4)
    (image * torch.from_numpy(weights).float()).sum().backward()
    grad = v.grad.numpy()
    eps = 1e-4
    fd = np.zeros_like(grad)
    for k in range(len(vertices)):
        for axis in range(3):
            plus, minus = vertices.astype(np.float64), vertices.astype(np.float64)
            plus[k, axis] += eps
            minus[k, axis] -= eps
            fd[k, axis] = (oracle(plus) - oracle(minus)) / (2 * eps)
    assert np.abs(fd).max() > 1
    np.testing.assert_allclose(grad, fd, atol=2e-3 * np.abs(fd).max())


def oracle_colours(vertices, faces, ids):
    tri = vertices[faces.astype(int)].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return (n[ids[ids >= 0]] + 1) / 2
