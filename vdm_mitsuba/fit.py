"""``fit``: recover a VDM brush from a target, a VDM EXR or a mesh in brush space.

The grid's normal maps are matched to the target's, rendered from the same random cameras
(and sampler seed) each iteration. A target also offers its surface itself: a symmetric
nearest-point (Chamfer) term pulls grid vertices onto it and it onto the grid, which recovers
large overhangs that normals alone reach only slowly (SPEC section 4).
"""
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from .config import FitConfig, RenderConfig
from .errors import InputError
from .files import read_exr
from .grid import grid_faces, vdm_to_vertices
from .loop import Step
from .meshes import MESH_SUFFIXES, read_mesh, surface_points
from .render import NormalRenderer

DISPLACED = 1e-3  # radii: a vertex this far from its rest position counts as displaced


def displaced_pixels(vdm: np.ndarray) -> np.ndarray:
    """(R*R,) bool: the grid vertices of an (R, R, 3) VDM that are displaced."""
    return np.linalg.norm(vdm, axis=-1).ravel() > DISPLACED


def load_target(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The target's vertices (V, 3), faces (F, 3) and displaced-vertex flags (V,) in brush space."""
    path = Path(path)
    if path.suffix.lower() == ".exr":
        vdm = read_exr(path)
        return vdm_to_vertices(vdm), grid_faces(vdm.shape[0]), displaced_pixels(vdm)
    if path.suffix.lower() in MESH_SUFFIXES:
        vertices, faces = read_mesh(path)
        extent = np.abs(vertices[:, :2]).max()
        if extent > 2.0:
            raise InputError(f"{path}: expected a mesh in brush space (base on z = 0 inside the unit disk), "
                             f"but it reaches {extent:.3g} radii from the centre; scale it first")
        return vertices, faces, np.abs(vertices[:, 2]) > DISPLACED
    raise InputError(f"{path}: expected a VDM (.exr) or a mesh ({', '.join(MESH_SUFFIXES)})")


class NormalMatch:
    """Mean squared difference between the grid's normal maps and the target's, same cameras."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, render: RenderConfig):
        self.vertices = torch.from_numpy(np.asarray(vertices, np.float32))
        self.renderer = NormalRenderer(faces, len(vertices), render.resolution, render.views, render.fov, render.device,
                                       render.normal_space)

    def __call__(self, step: Step) -> torch.Tensor:
        target = self.renderer.render(self.vertices, step.cameras, seed=step.render_seed)
        return ((step.normals - target) ** 2).mean()


class SurfaceMatch:
    """Symmetric mean squared nearest-point distance between grid vertices and target points.

    points : (P, 3) samples of the target surface (vertices and, for coarse meshes, more).
    """

    def __init__(self, points: np.ndarray):
        self.points = torch.from_numpy(np.asarray(points, np.float32))
        self.tree = cKDTree(points)

    def __call__(self, step: Step) -> torch.Tensor:
        v = step.vertices
        current = v.detach().numpy()
        _, to_target = self.tree.query(current, workers=-1)
        _, to_grid = cKDTree(current).query(self.points.numpy(), workers=-1)
        return (((v - self.points[to_target]) ** 2).sum(1).mean()
                + ((v[to_grid] - self.points) ** 2).sum(1).mean())


class FitLoss:
    """The sum of the terms ``fit`` was configured to match."""

    def __init__(self, target: tuple[np.ndarray, np.ndarray], fit: FitConfig, render: RenderConfig,
                 grid_vertices: int):
        self.terms = []
        if fit.match in ("normals", "both"):
            self.terms.append((1.0, NormalMatch(*target, render)))
        if fit.match in ("surface", "both") and fit.surface_weight > 0:
            # At least two target points per grid vertex, so a coarse mesh pulls like a dense one.
            points = surface_points(*target, count=2 * grid_vertices - len(target[0]))
            self.terms.append((fit.surface_weight, SurfaceMatch(points)))

    def __call__(self, step: Step) -> torch.Tensor:
        return sum(weight * term(step) for weight, term in self.terms)
