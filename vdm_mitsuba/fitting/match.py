"""The optimisation route's loss: the grid's normal maps matched to the target's, rendered from
the same random cameras (and sampler seed) each iteration, and the target's surface itself, a
symmetric nearest-point (Chamfer) term that recovers large overhangs that normals alone reach
only slowly (SPEC section 4)."""
import numpy as np
import torch
from scipy.spatial import cKDTree

from ..config import FitConfig, RenderConfig
from ..meshes import surface_points
from ..render import NormalRenderer
from ..step import Step


class NormalMatch:
    """Mean squared difference between the grid's normal maps and the target's, same cameras,
    rendered at the resolution of the grid's (which a coarse-to-fine run raises level by level)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, render: RenderConfig):
        # On the loop's device: dr.wrap picks the Dr.Jit backend from the tensor's device.
        device = "cuda" if render.device == "cuda" else "cpu"
        self.vertices = torch.from_numpy(np.asarray(vertices, np.float32)).to(device)
        self.faces, self.render = faces, render
        self.renderers = {}  # by render resolution

    def __call__(self, step: Step) -> torch.Tensor:
        resolution = step.normals.shape[1]
        if resolution not in self.renderers:
            r = self.render
            self.renderers[resolution] = NormalRenderer(self.faces, len(self.vertices), resolution, r.views, r.fov,
                                                        r.device, r.normal_space, static=True)
        target = self.renderers[resolution].render(self.vertices, step.cameras, seed=step.render_seed)
        return ((step.normals - target) ** 2).mean()


def nearest_points_tree(points: np.ndarray) -> cKDTree:
    """A KD-tree for nearest-point searches; unbalanced and uncompacted, which here builds in
    half the time and answers the surface term's queries in half the time too (at 512 px)."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


class SurfaceMatch:
    """Symmetric mean squared nearest-point distance between grid vertices and target points.

    points : (P, 3) samples of the target surface (vertices and, for coarse meshes, more).
    samples: grid vertices and target points drawn afresh each iteration (step.generator) for
             each direction of the term, or 0 for all of them. A fine grid's nearest-point
             searches cost more than the rest of its step: at 512 px, seconds, all of them.
    """

    def __init__(self, points: np.ndarray, samples: int = 0):
        self.points_cpu = np.asarray(points, np.float32)
        self.points = torch.from_numpy(self.points_cpu)
        self.tree = nearest_points_tree(self.points_cpu)
        self.samples = samples

    def _draw(self, count: int, step: Step):
        """This iteration's sample of ``count`` items: sorted indices, or a slice of all of them."""
        if not self.samples or self.samples >= count:
            return slice(None)
        return torch.randperm(count, generator=step.generator)[: self.samples].sort().values.numpy()

    def __call__(self, step: Step) -> torch.Tensor:
        v = step.vertices
        if self.points.device != v.device:  # moved once, to the loop's device
            self.points = self.points.to(v.device)
        current = v.detach().cpu().numpy()  # the nearest-point searches run on the CPU
        grid, points = self._draw(len(current), step), self._draw(len(self.points_cpu), step)
        _, to_target = self.tree.query(current[grid], workers=-1)
        _, to_grid = nearest_points_tree(current).query(self.points_cpu[points], workers=-1)
        to_target, to_grid = (torch.from_numpy(i).to(v.device) for i in (to_target, to_grid))
        # index_select, not v[to_grid]: many points share a nearest vertex, and the backward of
        # plain indexing adds repeats with unordered atomics (a seeded run would not repeat)
        return (((v[grid] - self.points[to_target]) ** 2).sum(1).mean()
                + ((v.index_select(0, to_grid) - self.points[points]) ** 2).sum(1).mean())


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
            self.terms.append((fit.surface_weight, SurfaceMatch(points, fit.surface_samples)))

    def __call__(self, step: Step) -> torch.Tensor:
        return sum(weight * term(step) for weight, term in self.terms)
