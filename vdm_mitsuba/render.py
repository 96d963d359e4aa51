"""Normal maps of a triangle mesh from Mitsuba's differentiable ``aov`` integrator.

The mesh's vertex positions (and, where the normal space needs them, its vertex normals,
computed here in torch) are Dr.Jit variables; ``render`` is wrapped with ``dr.wrap`` so it
takes and returns torch tensors and torch's backward reaches the positions. All N views of an
iteration are rendered in one pass with Mitsuba's ``batch`` sensor (one film N R wide), which
SPEC section 4 measured faster than N separate renders. Only this module imports Mitsuba.

Normal spaces (docs/fidelity.md compares them with the release and the paper):
  release  the authors' ``normal_render``: smooth area-weighted vertex normals of the first
           view's clip-space positions (before the perspective divide), the same for all views.
  camera   smooth vertex normals, each view in its own camera frame (x right, y up, z towards
           the camera: a frontal face is (0.5, 0.5, 1)).
  world    face normals in brush space, +Z up: the flat plane is (0.5, 0.5, 1) from any view.
"""
import math
from dataclasses import dataclass

import numpy as np
import torch

from .backend import VARIANTS, mitsuba

BACKGROUND = 0.25  # grey behind the mesh, as in the authors' release
CLIP_NEAR, CLIP_FAR = 0.1, 1000.0  # the release's perspective (utils.sample_view_obj)


@dataclass(frozen=True)
class Camera:
    """A camera on a sphere around the brush centre, looking at it; +Z is up.

    elevation, azimuth in radians (elevation 0 is level with the brush plane).
    """

    elevation: float
    azimuth: float
    radius: float = 2.8
    fov: float = 45.0

    @property
    def origin(self) -> list[float]:
        ce = math.cos(self.elevation)
        return [self.radius * ce * math.cos(self.azimuth), self.radius * ce * math.sin(self.azimuth),
                self.radius * math.sin(self.elevation)]

    @property
    def frame(self) -> np.ndarray:
        """(3, 3) rows: the camera's right, up and backward (towards the camera) in brush space."""
        forward = -np.asarray(self.origin) / self.radius
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        return np.stack([right, np.cross(right, forward), -forward])


def sample_cameras(rng: np.random.Generator, count: int, elevation=(math.pi / 18, math.pi / 3),
                   radius: float = 2.8, fov: float = 45.0) -> list[Camera]:
    """``count`` cameras with elevation ~ U(elevation) and azimuth ~ U(0, 2 pi); by default
    10 to 60 degrees, the release's ``sample_view_obj`` (the paper's section 4 says 0 to 60)."""
    el = rng.uniform(*elevation, size=count)
    az = rng.uniform(0.0, 2 * math.pi, size=count)
    return [Camera(float(e), float(a), radius, fov) for e, a in zip(el, az, strict=True)]


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor, transform: np.ndarray | None = None) -> torch.Tensor:
    """(V, 3) unit area-weighted vertex normals, the release's ``compute_normal``: each vertex's
    sum of its faces' cross products (v1 - v0) x (v2 - v0), first multiplied by ``transform``
    (3, 3) if given, then normalised. faces: (F, 3) int64, counter-clockwise seen from the side
    the normal is on."""
    v0, v1, v2 = (vertices.index_select(0, faces[:, k]) for k in range(3))  # ordered backward (match.SurfaceMatch)
    cross = torch.linalg.cross(v1 - v0, v2 - v0)
    n = torch.zeros_like(vertices).index_add(0, faces.ravel(), cross.repeat_interleave(3, dim=0))
    if transform is not None:
        n = n @ torch.as_tensor(transform, dtype=n.dtype, device=n.device).T
    return n / n.norm(dim=1, keepdim=True).clamp_min(1e-20)


def release_normals(vertices: torch.Tensor, faces: torch.Tensor, camera: Camera) -> torch.Tensor:
    """(V, 3) unit normals as the release's ``normal_render`` computes them from ``camera``.

    It takes ``compute_normal`` of v_clip[..., :3] = (P mv v)_xyz. That map is linear plus a
    shift, so a face's cross product becomes det(C) C^-T times its brush-space one, C = P_3 R
    (P_3 = diag(1/t, -1/t, -(f+n)/(f-n)), t = tan(fov / 2), R the view rotation), and area weights
    carry over. The release's faces wind clockwise seen from above (base_mesh/plane.obj through
    its UV rasterisation), so its normals are the negated counter-clockwise ones; together
    (-det C) C^-T ~ diag(-t, t, (f-n)/(f+n)) R.
    """
    t = math.tan(math.radians(camera.fov) / 2)
    scale = np.diag([-t, t, (CLIP_FAR - CLIP_NEAR) / (CLIP_FAR + CLIP_NEAR)])
    return vertex_normals(vertices, faces, scale @ camera.frame)


class NormalRenderer:
    """Renders (N, R, R, 3) normal maps (n + 1) / 2 of a mesh with fixed ``faces``.

    faces : (F, 3) uint32 triangles, counter-clockwise seen from +Z (the brush normal).
    views: N cameras per call.  resolution: R pixels square.  normal_space: see the module.
    static: the mesh does not move between calls (a fit's target, seen from new cameras each
            step): its positions are set on the first call only, since setting them makes
            Mitsuba rebuild the scene, most of a render's cost (docs/fit.md).
    """

    def __init__(self, faces: np.ndarray, vertex_count: int, resolution: int, views: int,
                 fov: float = 45.0, device: str = "cpu", normal_space: str = "release", static: bool = False):
        mi = mitsuba(device)
        import drjit as dr

        self.mi, self.dr = mi, dr
        # One Dr.Jit thread on the CPU, set once: atomic gradient sums in a fixed order, so a seeded
        # or resumed run repeats bit for bit (docs/fidelity.md, "Runs that repeat").
        if VARIANTS[device].startswith("llvm"):  # cpu, and mps (whose renders are the CPU's)
            dr.set_thread_count(1)
        self.resolution, self.views, self.fov, self.normal_space = resolution, views, fov, normal_space
        self.static, self._placed = static, False
        self.faces = torch.from_numpy(np.asarray(faces, np.int64))
        smooth = normal_space != "world"  # shading normals interpolated from vertex normals
        mesh = mi.Mesh("grid", vertex_count, len(faces), has_vertex_normals=smooth, has_vertex_texcoords=False)
        mesh_params = mi.traverse(mesh)
        mesh_params["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).ravel())
        mesh_params.update()
        sensor = {"type": "batch", "sampler": {"type": "independent", "sample_count": 1},
                  "film": {"type": "hdrfilm", "width": views * resolution, "height": resolution,
                           "pixel_format": "rgb", "rfilter": {"type": "box"}}}
        for k in range(views):  # placeholder poses; distinct, or Mitsuba merges identical sensors
            origin = Camera(0.5, 2 * math.pi * k / views).origin
            sensor[f"view{k}"] = {"type": "perspective", "fov": fov, "fov_axis": "x",
                                  "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=[0, 0, 0],
                                                                             up=[0, 0, 1])}
        self.scene = mi.load_dict({"type": "scene", "integrator": {"type": "aov", "aovs": "nn:sh_normal"},
                                   "sensor": sensor, "mesh": mesh})
        self.params = params = mi.traverse(self.scene)
        scene, integrator, sensor = self.scene, self.scene.integrator(), self.scene.sensors()[0]
        r = np.arange(resolution)
        view, row, col, channel = np.meshgrid(np.arange(views), r, r, np.arange(3), indexing="ij")
        order = mi.UInt32(((row * views * resolution + view * resolution + col) * 3 + channel).ravel())

        # The wrapped function closes over the scene's parts, never over self: a cycle through
        # self would leave the scene (its Embree BVH, Dr.Jit buffers) to Python's cyclic GC, which
        # frees it whenever, on whichever thread collects (tqdm's monitor, a server's worker),
        # while this thread's Dr.Jit work may still use the memory (issue 33's heap corruption).
        @dr.wrap(source="torch", target="drjit")
        def render_drjit(vertices, normals, seed):
            # A fresh Point3f built from the wrapped tensor keeps the AD link (SPEC section 4).
            if vertices is not None:
                params["mesh.vertex_positions"] = dr.ravel(mi.Point3f(vertices[:, 0], vertices[:, 1], vertices[:, 2]))
            if normals is not None:  # set with the positions, so Mitsuba keeps them (no recompute)
                params["mesh.vertex_normals"] = dr.ravel(mi.Normal3f(normals[:, 0], normals[:, 1], normals[:, 2]))
            params.update()
            # Plain AD through one render, not mi.render's custom op: that re-renders the
            # adjoint with other sample positions, so the gradient would not be the one of
            # the image the loss saw (and each backward would cost a second render).
            film = integrator.render(scene, sensor, seed=seed, spp=1)  # (R, N R, 3)
            # Reorder to (N, R, R, 3) on the Dr.Jit side: dr.wrap hands back gradients of a
            # torch-side permute without their strides, which scrambles them.
            return mi.TensorXf(dr.gather(mi.Float, film.array, order), (views, resolution, resolution, 3))

        self._render = render_drjit

    def render(self, vertices: torch.Tensor, cameras: list[Camera], seed: int = 0) -> torch.Tensor:
        """(N, R, R, 3) float32 in [0, 1] for vertices (V, 3); differentiable w.r.t. ``vertices``.

        Mitsuba interpolates the vertex normals and normalises the result per pixel (the release
        interpolates without normalising; between vertex normals 10 degrees apart the two differ
        by 0.4% of the length)."""
        if len(cameras) != self.views:
            raise ValueError(f"cameras: expected {self.views}, got {len(cameras)}")
        for k, cam in enumerate(cameras):
            if cam.fov != self.fov:
                raise ValueError(f"cameras[{k}].fov: expected {self.fov}, got {cam.fov}")
            self.params[f"sensor.view{k}.to_world"] = self.mi.Transform4f().look_at(
                origin=cam.origin, target=[0, 0, 0], up=[0, 0, 1])
        faces = self.faces.to(vertices.device)
        if self.normal_space == "release":
            shading = release_normals(vertices, faces, cameras[0])  # the first view's, for all views
        elif self.normal_space == "camera":
            shading = vertex_normals(vertices, faces)
        else:
            shading = None
        normals = self._render(None if self._placed else vertices, shading, seed)
        self._placed = self.static
        hit = (normals.detach() != 0).any(dim=-1, keepdim=True)
        if self.normal_space == "camera":  # brush space to each view's frame: a rotation per view
            frames = torch.as_tensor(np.stack([cam.frame for cam in cameras]), dtype=normals.dtype,
                                     device=normals.device)
            normals = torch.einsum("nrcj,nij->nrci", normals, frames)
        return torch.where(hit, (normals + 1) / 2, torch.full_like(normals, BACKGROUND))
