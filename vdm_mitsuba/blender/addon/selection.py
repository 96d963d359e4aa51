"""Brush from Selection's region: the selected faces of a mesh, the centre and radius that
``vdm-mitsuba pick`` is given, and the 3D view's screen axes, all in the coordinates of the file
the sculpt is exported to (Blender's PLY exporter, Z up: world coordinates, the object's
transform applied; scene.export_sculpt).

What stays at rest is the selection's border (the edges of a selected face that no other
selected face shares), not the sculpted surface inside it, so both are taken from the border,
seen along the selection's normal (its area-weighted face normal), in the border's plane (through
the border vertices' mean):

- Centre: the 3D cursor wherever it lies within the border seen so (on the sculpted surface,
  under it or above it), else the centre of the circle that best fits the border (Kasa's
  algebraic fit); then projected along the normal onto the host at rest, a quadric height over
  that plane fitted to the border and the unselected surface within 1.5 radii.
- Radius: the largest distance in that plane from the centre to a border vertex.
- View: the 3D view's screen right and up (its view matrix's first two rows), or Blender's top
  view where there is no 3D view.
"""
from typing import NamedTuple

import numpy as np

from .scene import UserError

TOP_VIEW = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
BAND = 1.5  # radii: the surface at rest the host is fitted to (its quartic term is small within it)
AT_CURSOR = "the 3D cursor, projected onto the host at rest"
AT_BORDER = "the centre of the selection's border (the 3D cursor lies outside it), on the host at rest"


class Region(NamedTuple):
    faces: np.ndarray  # (S,) int64 the selected polygons, Blender's indices
    centre: np.ndarray  # (3,) world coordinates, on the host at rest
    radius: float  # world units
    centred: str  # AT_CURSOR or AT_BORDER: what the centre is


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
    edges = read(mesh.edges, "vertices", np.int64, 2)[border_edges]
    border = np.unique(edges)

    areas = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]) / 2  # (T, 3)
    normal = areas.sum(axis=0)
    normal /= max(np.linalg.norm(normal), 1e-30)
    origin, axes = vertices[border].mean(axis=0), plane_axes(normal)
    plane = (vertices - origin) @ axes.T  # (V, 2) every vertex seen along the normal, in the border's plane
    cursor2d = (np.asarray(cursor, np.float64) - origin) @ axes.T
    if within(cursor2d, plane[edges]):
        centre2d, centred = cursor2d, AT_CURSOR
    else:
        centre2d, centred = fitted_circle(plane[border]), AT_BORDER
    radius = float(np.linalg.norm(plane[border] - centre2d, axis=1).max())
    # the host at rest: the border and the unselected surface near it, not what the selection holds
    inside = np.zeros(len(vertices), bool)
    inside[corners[np.repeat(selected, count)]] = True
    inside[border] = False
    rest = ~inside & (np.linalg.norm(vertices - (origin + centre2d @ axes), axis=1) <= BAND * radius)
    heights = (vertices[rest] - origin) @ normal
    height = rest_height(plane[rest] - centre2d, heights, radius)
    return Region(faces, origin + centre2d @ axes + height * normal, radius, centred)


def plane_axes(normal: np.ndarray) -> np.ndarray:
    """(2, 3) two unit vectors perpendicular to ``normal`` and to each other."""
    helper = np.eye(3)[np.argmin(np.abs(normal))]
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(normal, first)])


def within(point: np.ndarray, segments: np.ndarray) -> bool:
    """Whether 2D ``point`` lies within the closed loops of ``segments`` ((E, 2, 2), in any order
    and direction): the even-odd rule, a ray towards +x crossing them."""
    a, b = segments[:, 0], segments[:, 1]
    straddles = (a[:, 1] > point[1]) != (b[:, 1] > point[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[:, 0] + (point[1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(straddles & (x > point[0])) % 2)


def fitted_circle(points: np.ndarray) -> np.ndarray:
    """The centre of the circle that best fits 2D ``points`` (N, 2): Kasa's fit, x^2 + y^2 =
    2 a x + 2 b y + c in the least squares."""
    mean = points.mean(axis=0)
    local = points - mean  # about the mean: well conditioned
    system = np.column_stack([2 * local, np.ones(len(local))])
    (a, b, _), *_ = np.linalg.lstsq(system, (local ** 2).sum(axis=1), rcond=None)
    return mean + (a, b)


def rest_height(plane: np.ndarray, heights: np.ndarray, radius: float) -> float:
    """The height at the centre of the host at rest: the quadric in (x, y) (about the centre, in
    units of ``radius``) fitted to the ``heights`` of the surface at rest at ``plane`` (N, 2);
    the border's plane (0) where there are too few points to fit one."""
    if len(plane) < 12:
        return 0.0
    x, y = (plane / radius).T
    terms = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    coefficients, *_ = np.linalg.lstsq(terms, heights, rcond=None)
    return float(coefficients[0])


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


def view_axes(context) -> tuple:
    """Screen right and up of the 3D view the operator runs in, world coordinates; top view without one."""
    space = context.space_data
    if space is None or space.type != "VIEW_3D":
        return TOP_VIEW
    view = np.array(space.region_3d.view_matrix)[:3, :3]  # world to view: its rows are the screen axes
    return tuple(view[0]), tuple(view[1])
