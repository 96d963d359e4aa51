"""``fit``: recover a VDM brush from a target, a VDM EXR or a sculpted mesh.

A mesh is first moved into brush space from the frame its boundary ring shows (vdm_mitsuba.frame).
A mesh whose UVs cover [0, 1]^2 without folding is baked exactly (vdm_mitsuba.bake); a sculpted
plane without such UVs is baked as exactly through a computed map (vdm_mitsuba.parameterize).
Otherwise the grid's normal maps are matched to the target's, rendered from the same random cameras
(and sampler seed) each iteration. A target also offers its surface itself: a symmetric
nearest-point (Chamfer) term pulls grid vertices onto it and it onto the grid, which recovers
large overhangs that normals alone reach only slowly (SPEC section 4).
"""
import dataclasses
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from scipy.spatial import cKDTree

from .bake import UVError, bake
from .config import FitConfig, RenderConfig, RunConfig
from .errors import InputError
from .files import read_exr
from .frame import Frame, border_vertices, read_frame
from .grid import grid_faces, vdm_to_vertices
from .meshes import MESH_SUFFIXES, MeshFile, read_mesh_file, surface_points, triangle_edges, weld
from .parameterize import disk_problem, harmonic_uvs, worst_stretch
from .render import NormalRenderer
from .step import Step
from .vdm import check_vdm, zero_border

DISPLACED = 1e-3  # radii: a vertex this far from its rest position counts as displaced


def displaced_pixels(vdm: np.ndarray) -> np.ndarray:
    """(R*R,) bool: the grid vertices of an (R, R, 3) VDM that are displaced."""
    return np.linalg.norm(vdm, axis=-1).ravel() > DISPLACED


class Target(NamedTuple):
    """A fit's target in brush space, as ``load_target`` read it."""

    vertices: np.ndarray  # (V, 3) float32, brush radii, +Z the normal
    faces: np.ndarray  # (F, 3) uint32
    displaced: np.ndarray  # (V,) bool: the vertices off the rest plane
    uvs: np.ndarray | None  # (V, 2) the mesh's own texture coordinates, if it has them
    edges: np.ndarray | None  # (E, 2) the sides of the mesh's polygons (meshes.MeshFile)
    frame: Frame | None  # how a mesh's frame was read (None for a VDM)


DEFAULT_FIT = FitConfig()


def load_target(path, fit: FitConfig = DEFAULT_FIT) -> Target:
    """The target at ``path``, a VDM or a mesh whose frame is read as ``fit`` says."""
    path = Path(path)
    if path.suffix.lower() == ".exr":
        return target_from_arrays(read_exr(path), str(path))
    if path.suffix.lower() in MESH_SUFFIXES:
        return mesh_target(str(path), read_mesh_file(path), fit)
    raise InputError(f"{path}: expected a VDM (.exr) or a mesh ({', '.join(MESH_SUFFIXES)})")


def target_from_arrays(target, name: str = "target", fit: FitConfig = DEFAULT_FIT) -> Target:
    """``load_target`` for an (H, W, 3) VDM array or a (vertices (V, 3), faces (F, 3)) mesh pair."""
    if isinstance(target, np.ndarray):
        vdm = check_vdm(target, name)
        return Target(vdm_to_vertices(vdm), grid_faces(vdm.shape[0]), displaced_pixels(vdm), None, None, None)
    try:
        vertices, faces = (np.asarray(a) for a in target)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a path, an (H, W, 3) VDM array or a (vertices, faces) pair") from None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3 or not len(faces):
        raise InputError(f"{name}: expected vertices (V, 3) and triangles (F, 3), "
                         f"got {vertices.shape} and {faces.shape}")
    if not np.isfinite(vertices).all() or faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"{name}: expected finite vertices and face indices below {len(vertices)}")
    faces = faces.astype(np.uint32)
    return mesh_target(name, MeshFile(vertices.astype(np.float32), faces, None, triangle_edges(faces)), fit)


def mesh_target(name: str, mesh: MeshFile, fit: FitConfig) -> Target:
    """A mesh target moved into brush space: its frame read from its boundary ring
    (vdm_mitsuba.frame), or taken as it is with ``fit.mesh_frame`` 'brush'."""
    vertices, faces = mesh.vertices, mesh.faces
    frame = Frame.kept(fit.up_axis) if fit.mesh_frame == "brush" else read_frame(name, vertices, faces, fit.up_axis)
    vertices = frame.to_brush(vertices)
    if fit.mesh_frame == "brush":
        check_brush_space(name, vertices)
    return Target(vertices, faces, np.abs(vertices[:, 2]) > DISPLACED, mesh.uvs, mesh.edges, frame)


def check_brush_space(name, vertices: np.ndarray) -> None:
    """A one-line InputError when mesh ``vertices`` (V, 3) reach far outside the unit disk."""
    extent = np.abs(vertices[:, :2]).max()
    if extent > 2.0:
        raise InputError(f"{name}: expected a mesh in brush space (base on z = 0 inside the unit disk), "
                         f"but it reaches {extent:.3g} radii from the centre; scale it first")


class Route(NamedTuple):
    """How a fit goes: its config with fit.method (and a mesh's up axis) resolved, the baked VDM
    (None for the optimisation), a line saying which route and why, and the worst stretch of the
    map a bake sampled the mesh through (vdm_mitsuba.parameterize.worst_stretch; None when optimised)."""

    config: RunConfig
    vdm: np.ndarray | None
    note: str
    stretch: float | None


def choose_route(config: RunConfig, target: Target) -> Route:
    """The route of a fit of ``target``, the first that applies: the mesh's own UVs when they allow
    an exact bake ('bake'); a computed map of a sculpted plane, baked as exactly ('parameterise',
    vdm_mitsuba.parameterize); the optimisation. ``fit.method`` other than 'auto' forces its
    route; a bake route forced on a mesh that does not allow it raises UVError with the reason."""
    fit = config.fit
    if target.frame is not None and fit.mesh_frame == "auto":  # recorded, so --config reads it alike
        config = dataclasses.replace(config, fit=dataclasses.replace(fit, up_axis=target.frame.up))
    if fit.method == "optimise":
        return Route(with_method(config, "optimise"), None, "optimised (method='optimise')", None)
    reasons = []
    for method, mapped in (("bake", own_map), ("parameterise", computed_map)):
        if fit.method not in ("auto", method):
            continue
        try:
            vertices, faces, uvs = mapped(target)
            vdm = zero_border(bake(vertices, faces, uvs, config.grid.resolution, cover=method == "bake"))
            if method == "bake":
                check_uv_border(target)
            why = reasons[0] if reasons else "method='parameterise'"
            note = ("baked from the mesh's UVs (exact)" if method == "bake" else
                    f"baked through a computed parameterisation (exact; {why})")
            return Route(with_method(config, method), vdm, note, worst_stretch(vertices, faces, uvs))
        except UVError as err:
            if fit.method == method:
                raise UVError(f"method {method}: {fit.target or 'the target'}: {err}", "method") from None
            reasons.append(str(err))
    why = "; ".join(dict.fromkeys(reasons))
    return Route(with_method(config, "optimise"), None, f"optimised: no exact bake, {why}", None)


NOT_A_MESH = "the target is a VDM image, not a mesh with UVs"


def own_map(target: Target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh and its own UVs; raises UVError when it has none."""
    if target.frame is None:
        raise UVError(NOT_A_MESH)
    if target.uvs is None:
        raise UVError("the mesh has no UVs")
    return target.vertices, target.faces, target.uvs


def check_uv_border(target: Target) -> None:
    """Raises UVError when the UVs put the mesh's border elsewhere than where it lies: UVs of
    another plane, or flipped, would bake a brush displaced by the difference."""
    _, faces, welded = weld(target.vertices, target.faces)
    border = np.isin(welded, border_vertices(faces))  # the mesh's own border, not a seam VTK opened
    if border.any():
        off = float(np.abs(target.vertices[border, :2] - (2 * target.uvs[border] - 1)).max())
        if off > DISPLACED:
            raise UVError(f"the UVs put the mesh's border up to {off:.3g} radii from where it lies")


def computed_map(target: Target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The welded mesh and its computed UVs (vdm_mitsuba.parameterize); raises UVError with the
    reason when the mesh is not a sculpted plane."""
    if target.frame is None:
        raise UVError(NOT_A_MESH)
    vertices, faces, welded = weld(target.vertices, target.faces)
    problem = disk_problem(vertices, faces)
    if problem is not None:
        raise UVError(problem)
    return vertices, faces, harmonic_uvs(vertices, faces, welded[target.edges])


def with_method(config: RunConfig, method: str) -> RunConfig:
    """``config`` with its fit's route set to ``method``."""
    return dataclasses.replace(config, fit=dataclasses.replace(config.fit, method=method))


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
