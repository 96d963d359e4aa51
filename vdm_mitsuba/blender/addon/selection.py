"""Brush from Selection's region: the selected faces of a mesh, the centre and radius that
``vdm-mitsuba pick`` is given, and the 3D view's screen axes, all in the coordinates of the file
the sculpt is exported to (Blender's PLY exporter, Z up: world coordinates, the object's
transform applied; scene.export_sculpt).

- Centre: the 3D cursor when it lies on the selection (the line through it along the
  selection's normal meets a selected face within 1 % of the selection's size), else the
  selection's centre on the surface: the area-weighted centroid of its faces moved along that
  normal onto the nearest selected face.
- Radius: the largest distance from the centre to a vertex of the selection's border (the edges
  of a selected face that no other selected face shares).
- View: the 3D view's screen right and up (its view matrix's first two rows), or Blender's top
  view where there is no 3D view.
"""
from typing import NamedTuple

import numpy as np

from .scene import UserError

ON_SELECTION = 0.01  # how near the cursor must be to the selection, in units of its size
TOP_VIEW = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


class Region(NamedTuple):
    faces: np.ndarray  # (S,) int64 the selected polygons, Blender's indices
    centre: np.ndarray  # (3,) world coordinates, on the selection
    radius: float  # world units
    at_cursor: bool  # whether the centre is the 3D cursor


def selected_region(obj, cursor, what: str) -> Region:
    """The region of mesh object ``obj``'s selected faces (its mesh up to date with Edit Mode);
    ``cursor`` the 3D cursor's world position."""
    mesh = obj.data
    selected = read(mesh.polygons, "select", bool)
    faces = np.flatnonzero(selected)
    if not faces.size:
        raise UserError(f"{what}: no face of {obj.name!r} is selected: select the detail's faces in Edit Mode")
    transform = np.array(obj.matrix_world)
    vertices = read(mesh.vertices, "co", np.float64, 3) @ transform[:3, :3].T + transform[:3, 3]
    corners = read(mesh.loops, "vertex_index", np.int64)
    first, count = read(mesh.polygons, "loop_start", np.int64), read(mesh.polygons, "loop_total", np.int64)
    triangles = vertices[fan(corners, first[faces], count[faces])]  # (T, 3, 3)

    border_edges = np.bincount(read(mesh.loops, "edge_index", np.int64)[np.repeat(selected, count)],
                               minlength=len(mesh.edges)) == 1
    if not border_edges.any():
        raise UserError(f"{what}: the selected faces of {obj.name!r} have no border (a closed surface): "
                        "select a patch of the surface around the detail")
    border = np.unique(read(mesh.edges, "vertices", np.int64, 2)[border_edges])

    areas = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]) / 2  # (T, 3)
    normal = areas.sum(axis=0)
    normal /= max(np.linalg.norm(normal), 1e-30)
    size = np.linalg.norm(np.ptp(triangles.reshape(-1, 3), axis=0))
    cursor = np.asarray(cursor, np.float64)
    near = line_hit(cursor, normal, triangles)
    if near is not None and abs(near) <= ON_SELECTION * size:
        centre, at_cursor = cursor, True
    else:
        weights = np.linalg.norm(areas, axis=1)
        centroid = (triangles.mean(axis=1) * weights[:, None]).sum(axis=0) / weights.sum()
        along = line_hit(centroid, normal, triangles)
        if along is None:
            raise UserError(f"{what}: the centre of the selected faces of {obj.name!r} does not lie over them: "
                            "place the 3D cursor on the detail (Shift + right click)")
        centre, at_cursor = centroid + along * normal, False
    radius = float(np.linalg.norm(vertices[border] - centre, axis=1).max())
    return Region(faces, centre, radius, at_cursor)


def read(collection, key: str, dtype, width: int = 1) -> np.ndarray:
    values = np.empty(len(collection) * width, dtype)
    collection.foreach_get(key, values)
    return values.reshape(-1, width) if width > 1 else values


def fan(corners: np.ndarray, first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """(T, 3) vertex indices of polygons (corner ``first`` onwards, ``count`` corners each) split
    into triangle fans from their first corner."""
    polygon = np.repeat(np.arange(len(first)), count - 2)
    k = np.arange(len(polygon)) - np.repeat(np.cumsum(count - 2) - (count - 2), count - 2) + 1  # 1 .. count - 2
    start = first[polygon]
    return np.stack([corners[start], corners[start + k], corners[start + k + 1]], axis=1)


def line_hit(origin: np.ndarray, direction: np.ndarray, triangles: np.ndarray) -> float | None:
    """The signed distance t nearest 0 at which origin + t direction meets one of ``triangles``
    ((T, 3, 3); Moller-Trumbore), or None when the line misses them all."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    ab, ac = b - a, c - a
    p = np.cross(direction, ac)
    det = np.einsum("ij,ij->i", ab, p)
    ok = np.abs(det) > 1e-30
    inverse = np.where(ok, 1 / np.where(ok, det, 1), 0)
    s = origin - a
    u = np.einsum("ij,ij->i", s, p) * inverse
    q = np.cross(s, ab)
    v = q @ direction * inverse
    t = np.einsum("ij,ij->i", ac, q) * inverse
    inside = ok & (u >= 0) & (v >= 0) & (u + v <= 1)
    return float(t[inside][np.argmin(np.abs(t[inside]))]) if inside.any() else None


def view_axes(context) -> tuple:
    """Screen right and up of the 3D view the operator runs in, world coordinates; top view without one."""
    space = context.space_data
    if space is None or space.type != "VIEW_3D":
        return TOP_VIEW
    view = np.array(space.region_3d.view_matrix)[:3, :3]  # world to view: its rows are the screen axes
    return tuple(view[0]), tuple(view[1])
