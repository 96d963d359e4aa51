"""The Mitsuba normal renderer: encoding, shape, gradients against finite differences, and each
normal space against an oracle written from the authors' release (its camera matrices included)."""
import math

import numpy as np
import pytest
import torch

from vdm_mitsuba.config import RenderConfig
from vdm_mitsuba.grid import grid_faces, rest_positions
from vdm_mitsuba.render import BACKGROUND, Camera, NormalRenderer, sample_cameras


def test_flat_plane_encodes_up_normal_over_grey():
    renderer = NormalRenderer(grid_faces(8), 64, 32, 2, normal_space="world")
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
    return surface_points(vertices, faces, cameras, resolution, seed)[0]


def test_gradient_matches_central_differences():
    """Mitsuba's aov gradient moves face normals, not the edges between faces (no silhouette
    terms, SPEC section 4). The oracle is the same image with each pixel's face held fixed:
    colour (n_f + 1) / 2, differentiated by central differences."""
    resolution, pixels = 10, 40
    x, y, _ = rest_positions(resolution).T
    vertices = rest_positions(resolution)
    vertices[:, 2] = 0.3 * np.exp(-(x * x + y * y) / 0.2)
    faces = grid_faces(resolution)
    renderer = NormalRenderer(faces, len(vertices), pixels, 2, normal_space="world")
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


# The release's camera and normal code, written out from Text2VDM's utils.py and
# nvdiff_render/util.py. Its world has +Y up and its brush in the XZ plane; brush (x, y, z) is
# release (x, z, -y), and a Camera(e, a) is its sample_view_obj with angle_x = -e and
# angle_y = -(a + pi / 2) (checked below by the camera positions).
TO_RELEASE = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])


def release_mvp(cam):
    def translate(x, y, z):
        return np.array([[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z], [0, 0, 0, 1.0]])

    def rotate_x(a):
        s, c = np.sin(a), np.cos(a)
        return np.array([[1, 0, 0, 0], [0, c, s, 0], [0, -s, c, 0], [0, 0, 0, 1.0]])

    def rotate_y(a):
        s, c = np.sin(a), np.cos(a)
        return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])

    y, n, f = np.tan(np.deg2rad(45) / 2), 0.1, 1000.0
    proj = np.array([[1 / y, 0, 0, 0], [0, 1 / -y, 0, 0], [0, 0, -(f + n) / (f - n), -(2 * f * n) / (f - n)],
                     [0, 0, -1, 0]])
    mv = translate(0, 0, -cam.radius) @ (rotate_x(-cam.elevation) @ rotate_y(-(cam.azimuth + np.pi / 2)))
    np.testing.assert_allclose(np.linalg.inv(mv)[:3, 3], TO_RELEASE @ cam.origin, atol=1e-12)
    return proj @ mv, mv


def release_mesh_faces(resolution):
    """create_mesh_from_vmap's triangles. Its vmap rasterises plane.obj's flipped UVs, so its rows
    run towards release -Z and its columns towards -X: release vertex k is grid vertex V-1-k."""
    faces = []
    for i in range(resolution - 1):
        for j in range(resolution - 1):
            a = i * resolution + j
            faces += [[a, a + 1, a + resolution], [a + 1, a + resolution + 1, a + resolution]]
    return np.array(faces)


def release_compute_normal(vertices, faces):
    v0, v1, v2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    face_normals = np.cross(v1 - v0, v2 - v0)
    vn = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vn, faces[:, k], face_normals)
    return vn / np.linalg.norm(vn, axis=1, keepdims=True)


def oracle_vertex_normals(vertices, cameras, space):
    """(N, V, 3) per view: each grid vertex's normal in ``space`` by the release's formulas."""
    r = int(round(np.sqrt(len(vertices))))
    released = (vertices.astype(np.float64) @ TO_RELEASE.T)[::-1]  # release vertex order
    faces = release_mesh_faces(r)
    out = []
    for cam in cameras:
        if space == "release":  # v_clip[0, :, :3] of the first view, for every view
            mvp = release_mvp(cameras[0])[0]
            clip = np.concatenate([released, np.ones((len(released), 1))], axis=1) @ mvp.T
            n = release_compute_normal(clip[:, :3], faces)
        else:  # the principled alternative: outward (+Y) normals turned by the view's mv
            n = -release_compute_normal(released, faces) @ release_mvp(cam)[1][:3, :3].T
        out.append(n[::-1])
    return np.stack(out)


def bumpy(resolution):
    x, y, _ = rest_positions(resolution).T
    vertices = rest_positions(resolution)
    vertices[:, 2] = 0.35 * np.exp(-((x - 0.3) ** 2 + (y + 0.2) ** 2) / 0.15) + 0.1 * x
    return vertices


def surface_points(vertices, faces, cameras, resolution, seed):
    """(N, R, R) triangle id (-1 background) and (N, R, R, 3) hit point of each pixel's sample,
    from Mitsuba's aov with the renderer's sensor and sampler seed."""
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
    scene = mi.load_dict({"type": "scene", "integrator": {"type": "aov", "aovs": "pi:prim_index,d:depth,p:position"},
                          "m": mesh, "sensor": sensor})
    image = np.array(mi.render(scene, seed=seed, spp=1)).reshape(resolution, len(cameras), resolution, -1)
    image = image.transpose(1, 0, 2, 3)
    ids = np.where(image[..., 1] > 0, image[..., 0].round(), -1).astype(int)
    return ids, image[..., 2:5].astype(np.float64)


def interpolate(vertex_normals, vertices, faces, ids, points):
    """Vertex normals interpolated barycentrically at ``points`` on triangles ``ids``, normalised."""
    tri = vertices[faces[ids].astype(int)].astype(np.float64)  # (..., 3 corners, 3)
    e1, e2, d = tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :], points - tri[..., 0, :]
    d11, d12, d22 = (e1 * e1).sum(-1), (e1 * e2).sum(-1), (e2 * e2).sum(-1)
    dp1, dp2 = (d * e1).sum(-1), (d * e2).sum(-1)
    b1 = (d22 * dp1 - d12 * dp2) / (d11 * d22 - d12 * d12)
    b2 = (d11 * dp2 - d12 * dp1) / (d11 * d22 - d12 * d12)
    corners = vertex_normals[faces[ids].astype(int)]
    n = (1 - b1 - b2)[..., None] * corners[..., 0, :] + b1[..., None] * corners[..., 1, :] \
        + b2[..., None] * corners[..., 2, :]
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


@pytest.mark.parametrize("space", ["release", "camera"])
def test_smooth_normal_spaces_match_the_release_formulas(space):
    """Each pixel's colour is (n + 1) / 2 of the oracle's vertex normals interpolated at the point
    Mitsuba's sample hit (renormalised, as Mitsuba's shading frame is), in the oracle's space."""
    resolution, pixels, seed = 10, 48, 5
    vertices, faces = bumpy(resolution), grid_faces(resolution)
    cameras = [Camera(math.radians(20), 0.7), Camera(math.radians(50), 2.9)]
    image = NormalRenderer(faces, len(vertices), pixels, 2, normal_space=space).render(
        torch.from_numpy(vertices), cameras, seed=seed).numpy()
    ids, points = surface_points(vertices, faces, cameras, pixels, seed)
    hit = ids >= 0
    assert 0.2 < hit.mean() < 0.95
    expected = np.full(image.shape, BACKGROUND)
    normals = oracle_vertex_normals(vertices, cameras, space)
    for k in range(len(cameras)):
        expected[k][hit[k]] = (interpolate(normals[k], vertices, faces, ids[k][hit[k]], points[k][hit[k]]) + 1) / 2
    np.testing.assert_allclose(image, expected, atol=2e-4)


@pytest.mark.parametrize("degrees, colour", [(10, (0.5, 0.96, 0.70)), (35, (0.5, 0.75, 0.93)),
                                             (60, (0.5, 0.62, 0.99))])
def test_release_space_flat_plane_colour_depends_on_the_first_view(degrees, colour):
    """The release's plane: (n + 1) / 2 of its first view's clip-space normal, for every view;
    the oracle's, and the figures the issue quotes for it."""
    cameras = [Camera(math.radians(degrees), 1.0), Camera(math.radians(45), 4.0)]
    image = NormalRenderer(grid_faces(8), 64, 24, 2).render(torch.from_numpy(rest_positions(8)), cameras)
    hit = (image - BACKGROUND).abs().sum(-1) > 1e-6
    expected = (oracle_vertex_normals(rest_positions(8), cameras, "release")[0, 0] + 1) / 2
    np.testing.assert_allclose(expected, colour, atol=5e-3)  # the two digits
    np.testing.assert_allclose(image[hit].numpy(), np.broadcast_to(expected, (int(hit.sum()), 3)), atol=1e-5)


def test_images_are_upright_and_not_mirrored_as_the_release_projects_them():
    """A triangle's centroid projected by the release's mvp (nvdiffrast: row 0 at clip y = -1,
    which its flipped projection makes the top) is where Mitsuba's pixel sees that triangle."""
    resolution, pixels = 6, 64
    vertices, faces = bumpy(resolution), grid_faces(resolution)
    cam = Camera(math.radians(40), 1.1)
    ids, _ = surface_points(vertices, faces, [cam], pixels, seed=0)
    released = vertices.astype(np.float64) @ TO_RELEASE.T
    checked = 0
    for f in range(0, len(faces), 5):
        centroid = np.append(released[faces[f].astype(int)].mean(axis=0), 1.0)
        clip = release_mvp(cam)[0] @ centroid
        col, row = ((clip[:2] / clip[3] + 1) / 2 * pixels).astype(int)
        if 0 <= row < pixels and 0 <= col < pixels:
            checked += 1
            assert f in ids[0, max(row - 1, 0):row + 2, max(col - 1, 0):col + 2]
    assert checked > 5


def test_smooth_normal_gradients_reach_the_vertices():
    """The release and camera spaces differentiate through the torch vertex normals; central
    differences of the same render (same samples) agree."""
    resolution, pixels = 6, 32
    vertices, faces = bumpy(resolution), grid_faces(resolution)
    cameras = [Camera(math.radians(30), 0.5), Camera(math.radians(55), 3.5)]
    weights = torch.from_numpy(np.random.default_rng(2).uniform(size=(2, pixels, pixels, 3))).float()
    for space in ("release", "camera"):
        renderer = NormalRenderer(faces, len(vertices), pixels, 2, normal_space=space)

        def loss(v, renderer=renderer):
            return float((renderer.render(torch.from_numpy(v), cameras, seed=3) * weights).sum())

        v = torch.from_numpy(vertices.copy()).requires_grad_(True)
        (renderer.render(v, cameras, seed=3) * weights).sum().backward()
        interior = [k for k in range(len(vertices)) if 0 < k // resolution < resolution - 1
                    and 0 < k % resolution < resolution - 1]
        eps, fd = 1e-3, []
        for k in interior:
            plus, minus = vertices.copy(), vertices.copy()
            plus[k, 2] += eps
            minus[k, 2] -= eps
            fd.append((loss(plus) - loss(minus)) / (2 * eps))
        grad = v.grad.numpy()[interior, 2]
        assert np.abs(fd).max() > 1
        np.testing.assert_allclose(grad, fd, atol=0.05 * np.abs(fd).max())


@pytest.mark.parametrize("space", ["world", "camera", "release"])
def test_a_static_mesh_renders_as_a_moving_one_from_every_camera(space):
    """A fit's target keeps its positions from the first call; each later view must still be
    the one a fresh upload gives (sensors moved, shading normals of the new camera)."""
    resolution = 12
    x, y, _ = rest_positions(resolution).T
    vertices = rest_positions(resolution)
    vertices[:, 2] = 0.4 * np.exp(-(x * x + y * y) / 0.2)
    vertices = torch.from_numpy(vertices)
    args = (grid_faces(resolution), len(vertices), 24, 2)
    static, moving = NormalRenderer(*args, normal_space=space, static=True), NormalRenderer(*args, normal_space=space)
    for seed in range(3):
        cameras = sample_cameras(np.random.default_rng(seed), 2)
        a, b = static.render(vertices, cameras, seed), moving.render(vertices, cameras, seed)
        assert torch.equal(a, b) and (a != BACKGROUND).any()


def test_the_cpu_renderer_runs_dr_jit_on_one_thread_so_gradients_repeat():
    """One thread, set once: the atomic sums that make vertex gradients keep their order (a pool
    shrunk for each backward pass and grown again could hang Dr.Jit 1.5)."""
    import drjit as dr

    from vdm_mitsuba.grid import vdm_to_vertices
    from vdm_mitsuba.initial import spike_vdm

    vertices = vdm_to_vertices(spike_vdm(32) * 0.5)
    renderer = NormalRenderer(grid_faces(32), len(vertices), 64, 2)
    assert dr.thread_count() == 1
    cameras = sample_cameras(np.random.default_rng(0), 2)
    weights = torch.from_numpy(np.random.default_rng(1).random((2, 64, 64, 3), np.float32))
    grads = []
    for _ in range(3):
        v = torch.from_numpy(vertices).requires_grad_(True)
        (renderer.render(v, cameras, seed=3) * weights).sum().backward()
        grads.append(v.grad.numpy())
    assert np.abs(grads[0]).max() > 0 and all(np.array_equal(grads[0], g) for g in grads[1:])


def test_a_renderer_is_freed_when_dropped_not_left_to_the_cyclic_gc():
    """No cycle holds a renderer's Mitsuba scene: it is freed by its last reference going, on the
    thread that drops it. Left to the cyclic GC it was freed by whichever thread collected (tqdm's
    monitor, a server's worker) while this one was inside Dr.Jit: issue 33's heap corruption
    (scripts/free_race.py)."""
    import gc
    import weakref

    faces, rest = grid_faces(8), torch.tensor(rest_positions(8), dtype=torch.float32)
    gc.collect()
    gc.disable()
    try:
        renderer = NormalRenderer(faces, len(rest), resolution=16, views=1)
        vertices = rest.clone().requires_grad_(True)
        renderer.render(vertices, [Camera(0.6, 0.3)]).sum().backward()
        gone = weakref.ref(renderer)
        del renderer
        assert gone() is None
    finally:
        gc.enable()
