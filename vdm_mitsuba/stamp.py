"""One dab of Blender's VDM draw brush, as Blender 5.0 applies it, over arrays.

Blender's draw brush with area-plane mapping and vector displacement (sculpt.cc and
brushes/draw_vector_displacement.cc; tests/integration/test_blender.py checks this against Blender 5.0.1):

1. Brush normal n: the area normal, the sum of the vertex normals (see vertex_normals) of the
   vertices within ``normal_radius_factor`` r (0.5 r by default) of the dab, each weighted by
   smoothstep(1 - d / (0.5 r)), normalised.
2. Frame: the stroke's transverse screen direction t = cos(a) right + sin(a) up (the view's
   screen axes in mesh coordinates; a = texture angle plus stroke rotation) is turned into the
   brush's Y = normalize(n x t) and X = Y x n (calc_brush_local_mat). For a view looking straight
   at the surface, brush X is screen-right rotated by a counter-clockwise.
3. Every vertex v with |v - c| < r (a sphere, falloff shape "sphere") moves by
   r s^2 (R X + G Y + B n), where (R, G, B) is the VDM sampled bilinearly with edges extended at
   ((v - c).X / r, (v - c).Y / r), and s is Blender's strength slider, which Blender squares.
   Constant falloff, no hardness, no masks, no symmetry.

Anchored strokes only choose r and a interactively: the drag length is the radius and the drag
direction the angle, with a drag straight down the screen giving a = 0 (an upright brush).
"""
import math
from dataclasses import dataclass

import numpy as np

from .axes import rotation
from .errors import InputError
from .grid import grid_faces
from .meshes import vertex_normals
from .vdm import check_vdm, sample
from .wording import Words, hint, named

NORMAL_RADIUS_FACTOR = 0.5  # Blender's brush.normal_radius_factor default

# Blender's numpad views: (screen right, screen up) in world coordinates.
VIEWS = {
    "top": ((1, 0, 0), (0, 1, 0)),
    "bottom": ((1, 0, 0), (0, -1, 0)),
    "front": ((1, 0, 0), (0, 0, 1)),
    "back": ((-1, 0, 0), (0, 0, 1)),
    "right": ((0, 1, 0), (0, 0, 1)),
    "left": ((0, -1, 0), (0, 0, 1)),
}


@dataclass(frozen=True)
class Dab:
    """One dab: centre (mesh units), radius (mesh units), Blender strength slider, angle (radians)."""
    location: tuple
    radius: float
    strength: float = 1.0
    angle: float = 0.0


def view_vectors(view: str) -> tuple | None:
    """A pick's ``view`` text as its (right, up) screen axes, each (3,) floats: a name of
    VIEWS (Blender's numpad views) or six numbers 'RX,RY,RZ,UX,UY,UZ' (a view
    orbited anywhere); None for 'auto'. Raises ValueError for anything else."""
    if view == "auto":
        return None
    if view in VIEWS:
        return tuple(tuple(float(c) for c in axis) for axis in VIEWS[view])
    numbers = [float(part) for part in view.split(",")]
    if len(numbers) != 6 or not all(math.isfinite(c) for c in numbers):
        raise ValueError(view)
    return tuple(numbers[:3]), tuple(numbers[3:])


def square_axes(right, up) -> bool:
    """Screen axes a view can have: both of unit length and square to each other (1e-3)."""
    lengths = [math.sqrt(sum(c * c for c in axis)) for axis in (right, up)]
    square = abs(sum(a * b for a, b in zip(right, up, strict=True))) <= 1e-3
    return square and all(abs(length - 1) <= 1e-3 for length in lengths)


def screen_axes(view: str, up_axis: str, normal: np.ndarray) -> tuple[str, np.ndarray, np.ndarray]:
    """The view's name (for 'auto', the numpad view looking most directly along -``normal``) and
    its screen right and up in the file's axes: Blender's named views turned by the up axis."""
    to_file = rotation(up_axis).T  # Blender's world axes (Z up) in the file's
    named = {name: (to_file @ right, to_file @ up) for name, (right, up) in VIEWS.items()}
    if view == "auto":
        view = max(named, key=lambda name: float(np.cross(*named[name]) @ normal))  # towards the viewer
    if view in named:
        return view, *named[view]
    right, up = view_vectors(view)
    return view, np.asarray(right, float), np.asarray(up, float)


def area_normal(vertices: np.ndarray, normals: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """(3,) Blender's area normal at ``center``, or None when no vertex lies within the normal radius."""
    sample_radius = radius * NORMAL_RADIUS_FACTOR
    d = np.linalg.norm(vertices - center, axis=1)
    near = d <= sample_radius
    p = 1 - d[near] / sample_radius
    total = (normals[near] * (3 * p * p - 2 * p ** 3)[:, None]).sum(axis=0)
    length = np.linalg.norm(total)
    return total / length if length > 0 else None


def brush_frame(normal: np.ndarray, right, up, angle: float = 0.0) -> np.ndarray:
    """(3, 3) rows X, Y, n of the brush frame for a view with screen axes ``right``, ``up``."""
    transverse = np.cos(angle) * np.asarray(right, float) + np.sin(angle) * np.asarray(up, float)
    y = np.cross(normal, transverse)
    length = np.linalg.norm(y)
    if length < 1e-6:
        raise InputError(Words("the view's screen direction is parallel to the surface normal at the dab; "
                               "pick another view (", hint("view", "right"), " or ", hint("view", "front"), ")"))
    y /= length
    return np.stack([np.cross(y, normal), y, normal])


def apply_dab(vertices: np.ndarray, faces: np.ndarray, vdm: np.ndarray, dab: Dab, view=VIEWS["top"],
              angle_weighted: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices after one dab, and the (3, 3) brush frame used (rows X, Y, n).

    ``angle_weighted``: which vertex normals the area normal sums (see vertex_normals).
    """
    center = np.asarray(dab.location, np.float64)
    vertices64 = vertices.astype(np.float64)
    offset = vertices64 - center
    inside = np.linalg.norm(offset, axis=1) < dab.radius
    at = named("at", tuple(center), " ".join(f"{c:g}" for c in center))  # the dab's point, as --at takes it
    if not inside.any():
        raise InputError(Words(at, f": no vertex within the radius {dab.radius:g}; expected a point on the mesh"))
    normal = area_normal(vertices64, vertex_normals(vertices64, faces, angle_weighted), center, dab.radius)
    if normal is None:
        raise InputError(Words(at, f": no vertex within {NORMAL_RADIUS_FACTOR:g} x the radius {dab.radius:g} "
                               "to take the surface normal from; expected a point on the mesh"))
    frame = brush_frame(normal, *view, dab.angle)
    xy = offset[inside] @ frame[:2].T / dab.radius
    rgb = sample(vdm, xy).astype(np.float64)
    moved = vertices64.copy()
    moved[inside] += dab.radius * dab.strength ** 2 * (rgb @ frame)
    return moved.astype(np.float32), frame


def stamp(vertices: np.ndarray, faces: np.ndarray, vdm: np.ndarray, dabs: list, view=VIEWS["top"]) -> tuple:
    """(V, 3) vertices after ``dabs`` applied in order (each sees the mesh the last one left), and their frames.

    The first dab takes the mesh's own (angle-weighted) normals, later ones sculpt mode's
    recomputed normals. Blender recomputes them per BVH node, all the vertices of a node an
    earlier stroke touched, so on a curved mesh a later dab near but outside earlier ones can
    differ slightly; on flat regions and over earlier dabs the two agree.
    """
    vdm = check_vdm(vdm)
    if len(faces) == 0:
        raise InputError("mesh: expected a mesh with faces, found none")
    frames = []
    for k, dab in enumerate(dabs):
        if not dab.radius > 0:
            raise InputError.bad_value("radius", dab.radius, "a positive radius in mesh units", f"{dab.radius:g}")
        vertices, frame = apply_dab(vertices, faces, vdm, dab, view, angle_weighted=k == 0)
        frames.append(frame)
    return vertices, frames


def builtin_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float32 vertices and (F, 3) uint32 faces of ``plane`` or ``sphere``.

    plane: a 256 x 256 vertex grid over [-1.5, 1.5]^2 at z = 0, +Z up (room for a radius-1 dab
    anywhere near the middle). sphere: a unit icosphere, 163,842 vertices (edges about 0.01).
    """
    if name == "plane":
        n = 256
        c = np.linspace(-1.5, 1.5, n)
        y, x = np.meshgrid(c[::-1], c, indexing="ij")  # row 0 at +Y, like the VDM grid
        vertices = np.stack([x, y, np.zeros_like(x)], axis=-1).reshape(-1, 3)
        return vertices.astype(np.float32), grid_faces(n)
    if name == "sphere":
        import pyvista as pv

        sphere = pv.Icosphere(radius=1.0, nsub=7)
        return np.asarray(sphere.points, np.float32), sphere.faces.reshape(-1, 4)[:, 1:].astype(np.uint32)
    raise ValueError(f"unknown built-in mesh {name!r}")
