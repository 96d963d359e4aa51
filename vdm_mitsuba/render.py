"""Normal maps of a triangle mesh from Mitsuba's differentiable ``aov`` integrator.

The mesh's vertex positions are Dr.Jit variables; ``render`` is wrapped with ``dr.wrap`` so it
takes and returns torch tensors and torch's backward reaches the positions. All N views of an
iteration are rendered in one pass with Mitsuba's ``batch`` sensor (one film N R wide), which
SPEC section 4 measured faster than N separate renders. Only this module imports Mitsuba.
"""
import contextlib
import math
from dataclasses import dataclass

import numpy as np
import torch

from .backend import mitsuba

BACKGROUND = 0.25  # grey behind the mesh, as in the authors' release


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


def sample_cameras(rng: np.random.Generator, count: int, elevation=(math.pi / 18, math.pi / 3),
                   radius: float = 2.8, fov: float = 45.0) -> list[Camera]:
    """``count`` cameras with elevation ~ U(elevation) and azimuth ~ U(0, 2 pi); by default
    10 to 60 degrees, the release's ``sample_view_obj`` (the paper's section 4 says 0 to 60)."""
    el = rng.uniform(*elevation, size=count)
    az = rng.uniform(0.0, 2 * math.pi, size=count)
    return [Camera(float(e), float(a), radius, fov) for e, a in zip(el, az)]


class NormalRenderer:
    """Renders (N, R, R, 3) normal maps (n + 1) / 2 of a mesh with fixed ``faces``.

    faces : (F, 3) uint32 triangles.  views: N cameras per call.  resolution: R pixels square.
    Normals are world-space shading normals (the face normals of the mesh), +Z the brush normal.
    """

    def __init__(self, faces: np.ndarray, vertex_count: int, resolution: int, views: int,
                 fov: float = 45.0, device: str = "cpu"):
        mi = mitsuba(device)
        import drjit as dr

        self.mi, self.dr = mi, dr
        self.resolution, self.views, self.fov = resolution, views, fov
        mesh = mi.Mesh("grid", vertex_count, len(faces), has_vertex_normals=False, has_vertex_texcoords=False)
        mesh_params = mi.traverse(mesh)
        mesh_params["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).ravel())
        mesh_params.update()
        sensor = {"type": "batch", "sampler": {"type": "independent", "sample_count": 1},
                  "film": {"type": "hdrfilm", "width": views * resolution, "height": resolution,
                           "pixel_format": "rgb", "rfilter": {"type": "box"}}}
        for k in range(views):  # placeholder poses; distinct, or Mitsuba merges identical sensors
            origin = Camera(0.5, 2 * math.pi * k / views).origin
            sensor[f"view{k}"] = {"type": "perspective", "fov": fov, "fov_axis": "x",
                                  "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=[0, 0, 0], up=[0, 0, 1])}
        self.scene = mi.load_dict({"type": "scene", "integrator": {"type": "aov", "aovs": "nn:sh_normal"},
                                   "sensor": sensor, "mesh": mesh})
        self.params = mi.traverse(self.scene)
        self._integrator, self._sensor = self.scene.integrator(), self.scene.sensors()[0]

        @dr.wrap(source="torch", target="drjit")
        def render_drjit(vertices, seed):
            # A fresh Point3f built from the wrapped tensor keeps the AD link (SPEC section 4).
            self.params["mesh.vertex_positions"] = dr.ravel(mi.Point3f(vertices[:, 0], vertices[:, 1], vertices[:, 2]))
            self.params.update()
            # Plain AD through one render, not mi.render's custom op: that re-renders the
            # adjoint with other sample positions, so the gradient would not be the one of
            # the image the loss saw (and each backward would cost a second render).
            film = self._integrator.render(self.scene, self._sensor, seed=seed, spp=1)  # (R, N R, 3)
            # Reorder to (N, R, R, 3) on the Dr.Jit side: dr.wrap hands back gradients of a
            # torch-side permute without their strides, which scrambles them.
            return mi.TensorXf(dr.gather(mi.Float, film.array, self._order), (views, resolution, resolution, 3))

        r = np.arange(resolution)
        view, row, col, channel = np.meshgrid(np.arange(views), r, r, np.arange(3), indexing="ij")
        self._order = mi.UInt32(((row * views * resolution + view * resolution + col) * 3 + channel).ravel())

        self._render = render_drjit

    @contextlib.contextmanager
    def deterministic_gradients(self):
        """Runs Dr.Jit's kernels on one thread inside the block (meant for the backward pass).

        Vertex gradients are sums over pixels accumulated with atomics; across threads their
        order, and so the last bits, vary from run to run, and the optimisation amplifies those
        bits. One thread fixes the order, so a seeded run, or a resumed one, repeats exactly.
        """
        threads = self.dr.thread_count()
        self.dr.set_thread_count(1)
        try:
            yield
        finally:
            self.dr.set_thread_count(threads)

    def render(self, vertices: torch.Tensor, cameras: list[Camera], seed: int = 0) -> torch.Tensor:
        """(N, R, R, 3) float32 in [0, 1] for vertices (V, 3); differentiable w.r.t. ``vertices``."""
        if len(cameras) != self.views:
            raise ValueError(f"cameras: expected {self.views}, got {len(cameras)}")
        for k, cam in enumerate(cameras):
            if cam.fov != self.fov:
                raise ValueError(f"cameras[{k}].fov: expected {self.fov}, got {cam.fov}")
            self.params[f"sensor.view{k}.to_world"] = self.mi.Transform4f().look_at(
                origin=cam.origin, target=[0, 0, 0], up=[0, 0, 1])
        normals = self._render(vertices, seed)
        hit = (normals.detach() != 0).any(dim=-1, keepdim=True)
        return torch.where(hit, (normals + 1) / 2, torch.full_like(normals, BACKGROUND))
