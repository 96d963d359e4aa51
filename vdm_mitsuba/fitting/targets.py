"""A fit's target read into brush space: a VDM EXR or array, or a sculpted mesh moved out of the
frame its boundary ring shows (vdm_mitsuba.fitting.frame)."""
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..config import FitConfig
from ..errors import InputError
from ..exchange.images import read_exr
from ..exchange.meshes import MESH_SUFFIXES, MeshFile, mesh_from_arrays, read_mesh_file
from ..grid import grid_faces, vdm_to_vertices
from ..vdm import check_vdm
from .frame import Frame, read_frame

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
    expected = "a path, an (H, W, 3) VDM array or a (vertices, faces) pair"
    return mesh_target(name, mesh_from_arrays(target, name, expected), fit)


def mesh_target(name: str, mesh: MeshFile, fit: FitConfig) -> Target:
    """A mesh target moved into brush space: its frame read from its boundary ring
    (vdm_mitsuba.fitting.frame), or taken as it is with ``fit.mesh_frame`` 'brush'."""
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
