"""The frame a sculpt was exported in, read from its boundary ring, and the move into brush space.

Brush space: the plane at rest on z = 0 over [-1, 1]^2, +Z its normal, one unit one brush
radius. Artists' files are otherwise (SPEC section 6): Blender's OBJ exporter writes Y up, -Z
forward by default (Blender's (x, y, z) as (x, z, -y)), and ZBrush's and 3D-Coat's OBJ files are
Y up too; Blender's PLY exporter keeps Z up; both apply the object's scale and location. A
sculpted plane keeps its border at rest, so its boundary ring shows the frame:

- the up axis: the ring's vector area (1/2 sum of p_i x p_i+1 along the loop as the faces wind
  it) points to the side the faces face; the nearest of +-X, +-Y, +-Z is taken;
- the rotation turns the up axis onto +Z about the axis square to both, e.g. Y up:
  (x, y, z) -> (x, -z, y), which undoes Blender's OBJ export; -Z up turns about X;
- the centre: the middle of the ring's bounding square, on the ring's plane;
- the scale: the ring's half-width becomes one radius, so a square plane's edge lands on the
  unit square's and a round plane's on the inscribed disk.
"""
from dataclasses import dataclass

import numpy as np

from ..axes import FILE_UP, rotation
from ..errors import InputError
from ..wording import Words, hint

FLAT = 1e-3  # radii: a ring vertex this far off the ring's plane is displaced (fitting.targets.DISPLACED)
# A Z-up mesh centred on the origin whose ring spans this share of the unit square is taken as
# brush space already and used as it is: a grid at VDM pixel centres (vdm_to_vertices) spans
# 1 - 1/R of it, and the result stays bit for bit what it was before frames were read.
BRUSH_SPAN = (0.9, 1 + FLAT)
KNOWN = {FILE_UP[".obj"]: " (Blender's, ZBrush's and 3D-Coat's OBJ default)"}


@dataclass(frozen=True)
class Frame:
    """How a mesh's positions become brush space: brush = rotation(up) @ (file - centre) / unit.

    up: the file's axis that becomes +Z.  centre: (3,) file units.  unit: file units per radius.
    as_is: the file is in brush space already and its positions are used unchanged.
    line: what was read, in one line for the user (Words: its keywords named by each door).
    """

    up: str
    centre: tuple
    unit: float
    as_is: bool
    line: Words

    @classmethod
    def as_it_is(cls, line: Words) -> "Frame":
        return cls("Z", (0.0, 0.0, 0.0), 1.0, True, line)

    @classmethod
    def kept(cls, up: str) -> "Frame":
        """The frame of ``mesh_frame='brush'``: the file's units and placement, turned from ``up``."""
        if up in ("auto", "Z"):
            return cls.as_it_is(Words("read as brush space, as it is (", hint("mesh_frame", "brush"), ")"))
        return cls(up, (0.0, 0.0, 0.0), 1.0, False,
                   Words(f"read as brush space turned from {_label(up)} up (", hint("mesh_frame", "brush"), " ",
                         hint("up_axis", up), ")"))

    def to_brush(self, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) float32 brush-space positions of the file's ``vertices`` (V, 3)."""
        if self.as_is:
            return vertices
        moved = (np.asarray(vertices, np.float64) - self.centre) @ rotation(self.up).T / self.unit
        return moved.astype(np.float32)


def border_vertices(faces: np.ndarray) -> np.ndarray:
    """Indices of the vertices on an edge that only one triangle has (the mesh's boundary)."""
    from ..meshes import edge_counts

    edges, count = edge_counts(faces)
    return np.unique(edges[count == 1])


def read_frame(name: str, vertices: np.ndarray, faces: np.ndarray, up_axis: str = "auto") -> Frame:
    """The frame of a sculpted plane from its boundary ring (the boundary loop around the most
    area: a hole's loop lies inside it), with the up axis given or, for 'auto', read from the ring.
    Raises InputError, one line naming ``name``, for a closed mesh, a ring tilted off the axes and
    a displaced border (not flat)."""
    import igl

    from ..meshes import weld

    welded, welded_faces, _ = weld(vertices, faces)
    loops = igl.boundary_loop_all(welded_faces)
    if not loops:
        raise InputError(Words(f"{name}: a closed mesh (no boundary), so no sculpted plane to read the brush's frame "
                               "from; expected a displaced plane with its border at rest, or ",
                               hint("mesh_frame", "brush"), " for a mesh already in brush space"))
    rings = [np.asarray(welded[loop], np.float64) for loop in loops]
    areas = [0.5 * np.cross(r - r.mean(0), np.roll(r, -1, axis=0) - r.mean(0)).sum(0) for r in rings]
    outer = int(np.argmax([np.linalg.norm(a) for a in areas]))
    ring, normal = rings[outer], areas[outer] / max(np.linalg.norm(areas[outer]), 1e-300)
    up = up_axis
    if up == "auto":
        k = int(np.argmax(np.abs(normal)))
        up = ("NEGATIVE_" if normal[k] < 0 else "") + "XYZ"[k]
    turned = ring @ rotation(up).T
    lo, hi = turned[:, :2].min(0), turned[:, :2].max(0)
    half = float((hi - lo).max()) / 2
    if half <= 0:
        raise InputError(f"{name}: its boundary ring has no extent across the {_label(up)} axis; "
                         "expected a sculpted plane")
    height = float(np.median(turned[:, 2]))
    off = float(np.abs(turned[:, 2] - height).max()) / half  # radii
    if off > FLAT:
        tilt = float(np.abs((ring - ring.mean(0)) @ normal).max()) / half
        if up_axis == "auto" and tilt <= FLAT:
            degrees = np.degrees(np.arccos(min(1.0, float(np.abs(normal).max()))))
            raise InputError(f"{name}: its boundary ring lies in a plane tilted {degrees:.3g} degrees "
                             f"from the {_label(up)} axis; expected a sculpt on a plane facing along X, Y or Z "
                             "(clear the object's rotation before exporting)")
        raise InputError(f"{name}: its border is displaced up to {off:.3g} radii off the plane of its boundary ring "
                         f"({_label(up)} up); expected the border at rest, within {FLAT:g} radii "
                         "(a brush is zero at its edge)")
    middle = np.array([*(lo + hi) / 2, height])
    if up == "Z" and np.abs(middle).max() <= FLAT and BRUSH_SPAN[0] <= half <= BRUSH_SPAN[1]:
        return Frame.as_it_is(Words(f"Z-up mesh in brush space ({_number(2 * half)} radii wide, centred on the "
                                    "origin): read as it is"))
    centre = rotation(up).T @ middle
    round_ = np.linalg.norm(turned[:, :2] - middle[:2], axis=1).max() < 1.02 * half  # a square's corners: 1.41
    names = ["".join(("-" if row[k] < 0 else "") + "xyz"[k] for k in range(3) if row[k]) for row in rotation(up)]
    known = Words(" (", hint("up_axis", up_axis), ")") if up_axis != "auto" else KNOWN.get(up, "")
    line = Words(f"{_label(up)}-up mesh", known, f", {'round, ' if round_ else ''}{_number(2 * half)} units wide at "
                 f"({', '.join(_number(c) for c in centre)}): read into brush space as X = {names[0]}, "
                 f"Y = {names[1]}, Z = {names[2]}, 1 radius = {_number(half)} unit{'' if half == 1 else 's'}")
    return Frame(up, tuple(float(c) for c in centre), half, False, line)


def _label(up: str) -> str:
    return up.replace("NEGATIVE_", "-")


def _number(value: float) -> str:
    return f"{float(value) + 0.0:.4g}" if abs(value) > 1e-9 else "0"
