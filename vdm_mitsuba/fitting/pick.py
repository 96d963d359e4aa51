"""``pick``: the brush that, stamped with the same centre, radius, view and angle on the host at
rest, gives back the sculpt; the inverse of vdm_mitsuba.stamp (Blender's VDM draw brush).

A dab moves each vertex B of the host at rest within the radius r of the centre c by
r VDM(q) . (X, Y, n), q = ((B - c).X / r, (B - c).Y / r) (stamp.py). So the VDM at q is
(S - B).(X, Y, n) / r for each such vertex's sculpted position S, linear between those points
and zero outside: exact when the host at rest is known (SPEC section 7), as good as its
estimate when not (vdm_mitsuba.fitting.host). In phases:

1. read: the sculpt, welded (VTK opens a mesh at its UV seams), the base, a selection's faces;
2. the region: the connected piece of surface around c inside the ring of vertices at rest at
   distance r (a detail may reach past r, the ring stays), or the faces selected; a disk;
3. the host at rest and the frame: the base, or the estimate; stamp's area normal of it, brush X
   and Y from the view and angle (stamp.brush_frame);
4. the bake: each region vertex at its place on the brush plane, holding its sculpted position
   less the host's height there, through the rasteriser (vdm_mitsuba.fitting.bake); the ring at 0;
5. the report: the frame in a line, the host's sag, the map's worst stretch, the distance of the
   baked brush to the region.
"""
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..axes import FILE_UP
from ..config import PickConfig
from ..errors import InputError
from ..exchange.meshes import MeshFile, mesh_from_arrays, read_mesh_file
from ..grid import grid_faces, vdm_to_vertices
from ..meshes import (
    REPORT_SAMPLES,
    connected_pieces,
    edge_counts,
    symmetric_surface_distance,
    triangle_edges,
    vertex_normals,
    weld,
)
from ..stamp import NORMAL_RADIUS_FACTOR, VIEWS, area_normal, brush_frame, screen_axes
from ..vdm import zero_border
from ..wording import Words, bare, hint, named, setting
from .bake import UVError, bake_points, points_to_vdm, signed_areas
from .frame import border_vertices
from .host import BAND, Host, estimate_host
from .mapping import topology_problem, worst_stretch
from .ring import CROSSED, FOLDED, LARGEST, MOVED, SETTLED, band_misfit, resting_scale


class Welded(NamedTuple):
    """The sculpt welded as the mesh at rest is (its seams coincide there: VTK opens a mesh at its
    UV seams), made once for any number of picks of it (``weld_sculpt``).

    faces : (F, 3) triangles over the welded vertices.  first : (W,) each welded vertex's first
    file vertex.  edges : (E, 2) the file polygons' sides, welded.  border : (W,) bool the mesh's
    own border.  normals : (W, 3) the sculpt's vertex normals (a band's, for the ring's check).
    """

    faces: np.ndarray
    first: np.ndarray
    edges: np.ndarray
    border: np.ndarray
    normals: np.ndarray


class PickInputs(NamedTuple):
    """What a pick reads, checked (``read_inputs``): the sculpt, the base (or None), the selected
    faces (file polygon indices, or None), the up axis 'auto' stands for, and the sculpt welded
    (None: welded by the pick; ``weld_sculpt`` once for many picks of one sculpt)."""

    mesh: MeshFile
    base: MeshFile | None
    faces: np.ndarray | None
    auto_up: str
    welded: Welded | None = None


def weld_sculpt(mesh: MeshFile, base: MeshFile | None) -> Welded:
    """``mesh`` welded as ``base`` (or itself, without one) is."""
    _, faces, welded = weld(*(mesh if base is None else base)[:2])
    first = np.zeros(welded.max() + 1, np.int64)
    first[welded[welded >= 0]] = np.flatnonzero(welded >= 0)
    border = np.zeros(len(first), bool)
    border[border_vertices(faces)] = True
    normals = vertex_normals(np.asarray(mesh.vertices, np.float64)[first], faces)
    return Welded(faces, first, welded[mesh.edges], border, normals)


class Picked(NamedTuple):
    """A picked brush and its report.

    vdm: (R, R, 3) float32.  frame: (3, 3) rows brush X, Y, n in the file's axes.
    view, up_axis: the view and up axis used ('auto' resolved), as PickConfig spells them.
    line: the frame in one line.  host: 'base' or 'estimated'.  sag: the host's largest
    distance from the brush plane over the region (radii).  stretch: the map's worst stretch
    (vdm_mitsuba.fitting.mapping.worst_stretch).  distance: the baked brush's symmetric surface
    distance to the region, flattened by the host (mean, max; radii).  rest: (welded vertex indices
    (N,), their places on the host at rest (N, 3) in the file's units): the region as the base gives
    it or as it was estimated, where a round trip stamps the brush back.
    """

    vdm: np.ndarray
    frame: np.ndarray
    view: str
    up_axis: str
    line: str
    host: str
    sag: float
    stretch: float
    distance: dict
    rest: tuple


class Region(NamedTuple):
    """The region: its triangles (Fr,) into the welded faces, their vertices (N,) sorted, and
    which of those (N,) bool stay at rest around it (the ring)."""

    faces: np.ndarray
    vertices: np.ndarray
    ring: np.ndarray


# --- 1. read ---

def read_inputs(config: PickConfig, given: dict | None = None) -> PickInputs:
    """The sculpt, base and faces ``config`` names, or ``given`` in memory instead ('mesh' and
    'base': (vertices, faces) pairs, 'faces': an int array); InputError, one line naming the
    input, for one that cannot be read, a base that does not match and faces that name none or
    do not exist; and for a centre farther than the radius from the surface."""
    given = given or {}
    mesh, base = read_sculpt_and_base(config, given, "pick")
    faces = None
    if "faces" in given or config.faces:
        faces = _read_faces(given.get("faces"), config.faces, mesh)
    check_centre(config, mesh if base is None else base)
    return PickInputs(mesh, base, faces, auto_up(config.mesh))


def auto_up(path: str) -> str:
    """The up axis 'auto' stands for in the file ``path``: Y for an OBJ, Z otherwise."""
    return FILE_UP.get(Path(path).suffix.lower(), "Z")


def read_sculpt_and_base(config, given: dict, command: str) -> tuple[MeshFile, MeshFile | None]:
    """The sculpt and the base (or None) ``config`` names (its ``mesh`` and ``base`` paths), or
    ``given`` in memory instead; InputError, one line naming the input, for one that cannot be
    read and a base that does not match."""
    if "mesh" not in given and not config.mesh:
        raise InputError(f"{command}: expected a mesh (a .ply or .obj path, or a (vertices, faces) pair)")
    mesh = _read_mesh(given.get("mesh"), config.mesh, "mesh")
    base = _read_mesh(given.get("base"), config.base, "base") if "base" in given or config.base else None
    if base is not None:
        _check_base(base, mesh, config.base or "base")
    return mesh, base


def _read_mesh(array, path: str, keyword: str) -> MeshFile:
    if array is not None:
        return mesh_from_arrays(array, keyword)
    return read_mesh_file(path)


def _check_base(base: MeshFile, mesh: MeshFile, name: str) -> None:
    """InputError unless ``base`` has the sculpt's vertices joined by the same polygons. Polygons,
    not triangles: a reader splits a quad along the diagonal its shape suggests, so a sculpted quad
    and its rest can be split otherwise (the base's split is the one used)."""
    counts = (len(base.vertices), len(base.faces)), (len(mesh.vertices), len(mesh.faces))
    if counts[0] != counts[1] or not np.array_equal(_sides(base), _sides(mesh)):
        found = (f"{counts[0][0]} vertices and {counts[0][1]} triangles, the sculpt {counts[1][0]} and {counts[1][1]}"
                 if counts[0] != counts[1] else "its polygons join other vertices than the sculpt's")
        raise InputError(Words(named("base", name), f": {found}; expected the mesh the sculpt was made from (the "
                               "same vertices and faces: an earlier save, a lower multires level)"))


def _sides(mesh: MeshFile) -> np.ndarray:
    """(E, 2) the sides of the mesh's polygons, each once, sorted."""
    return np.unique(np.sort(np.asarray(mesh.edges, np.int64), axis=1), axis=0)


def _read_faces(array, path: str, mesh: MeshFile) -> np.ndarray:
    name = path or "faces"
    if array is None:
        try:
            with warnings.catch_warnings():  # an empty file is refused below, in words of its own
                warnings.simplefilter("ignore")
                array = np.load(path) if path.lower().endswith(".npy") else np.loadtxt(path, dtype=np.int64, ndmin=1)
        except (OSError, ValueError) as err:
            raise InputError(Words(named("faces", name), f": expected face indices, one a line, or a .npy array "
                                   f"({err})")) from None
    faces = np.asarray(array)
    if faces.size and (faces.ndim != 1 or faces.dtype.kind not in "iu"):
        raise InputError(Words(named("faces", name), f": expected a list of integer face indices, got {faces.dtype} "
                               f"{faces.shape}"))
    if not faces.size:
        raise InputError(Words(named("faces", name), ": names no faces; expected the indices of the region's faces"))
    count = len(mesh.faces) if mesh.polygons is None else int(mesh.polygons.max()) + 1
    if faces.min() < 0 or faces.max() >= count:
        bad = int(faces.min() if faces.min() < 0 else faces.max())
        raise InputError(Words(named("faces", name), f": face {bad} is not one of the mesh's {count} faces "
                               "(counted from 0)"))
    return np.unique(faces.astype(np.int64))


def check_centre(config: PickConfig, mesh: MeshFile) -> None:
    """InputError when no vertex of ``mesh`` lies within the radius of the centre."""
    nearest = float(np.sqrt(((np.asarray(mesh.vertices, np.float64) - config.at) ** 2).sum(axis=1).min()))
    if nearest >= config.radius:
        raise InputError(Words(named("at", config.at, _words(config.at)), f": the mesh's nearest vertex is "
                               f"{nearest:.4g} units away, farther than the radius {config.radius:g}; expected a "
                               "point on or near the surface"))


# --- 2. the region ---

def radius_region(faces: np.ndarray, distance: np.ndarray, border: np.ndarray, rest_known: bool) -> Region:
    """The piece of surface around the centre inside the ring at rest at distance 1 (``distance``
    (V,) in radii: of the rest positions when they are known, else of the sculpt's). A detail's
    vertices carried past the ring stay in: unknown rest, the pieces outside that only the region
    touches and that reach neither the band's edge nor the mesh's ``border`` (V,) bool."""
    edges = triangle_edges(faces)
    inside = distance < 1
    labels = connected_pieces(len(distance), edges, inside)
    region = inside & (labels == labels[int(np.argmin(distance))])
    if not rest_known:
        outside = ~region
        out_labels = connected_pieces(len(distance), edges, outside)
        touching = edges[region[edges[:, 0]] != region[edges[:, 1]]].ravel()
        touched = np.unique(out_labels[touching[outside[touching]]])
        reaching = np.unique(out_labels[outside & ((distance >= BAND) | border)])
        region |= outside & np.isin(out_labels, np.setdiff1d(touched, reaching))
    chosen = np.flatnonzero(region[faces].any(axis=1))
    vertices = np.unique(faces[chosen])
    return Region(chosen, vertices, ~region[vertices])


def selected_region(faces: np.ndarray, selected: np.ndarray) -> Region:
    """The selected triangles (``selected`` (F,) bool), their border vertices the ring."""
    chosen = np.flatnonzero(selected)
    vertices = np.unique(faces[chosen])
    edges, count = edge_counts(faces[chosen])
    return Region(chosen, vertices, np.isin(vertices, edges[count == 1]))


def check_region(region: Region, faces: np.ndarray, border: np.ndarray, rest_known: bool, config: PickConfig) -> None:
    """InputError unless the region is a disk and, with the host to estimate, has the surface
    around it: selected faces in several pieces, a hole or a handle inside, the mesh's own border."""
    if config.faces:
        given, subject = named("faces", config.faces), "the selection"
    else:
        given, subject = radius_given(config), f"the region around at {_words(config.at)}"
    problem = topology_problem(faces[region.faces], subject, "a hole inside")
    if problem is not None:
        raise InputError(Words(given, f": {problem}; expected a disk of surface (one piece, no hole, no handle)"))
    if not rest_known and border[region.vertices].any():
        raise InputError(Words(given, f": {subject} reaches the mesh's own border, which leaves no band of surface "
                               "around it to estimate the host at rest from; pass ", hint("base", text="REST"),
                               " (the mesh before the detail) or a smaller radius"))


def radius_given(config: PickConfig):
    """The radius as an error names it: ``radius = 1`` (``--radius 1``)."""
    return setting("radius", config.radius, f"{config.radius:g}")


# --- 3. the host at rest and the frame ---


def known_host(rest: np.ndarray, faces: np.ndarray, region: Region, frame_of) -> Host:
    """The host at rest from the base: ``rest`` (V, 3) radii from the centre, the frame of its area
    normal over the vertices within half the radius, as stamp takes it (any piece of the mesh)."""
    near = np.linalg.norm(rest, axis=1) <= NORMAL_RADIUS_FACTOR
    around = faces[near[faces].any(axis=1)]  # every face of those vertices, in order: their normals exactly
    normal = area_normal(rest, vertex_normals(rest, around), np.zeros(3), 1.0) if around.size else None
    if normal is None:
        raise InputError(Words(bare("radius"), f": no vertex of the base within {NORMAL_RADIUS_FACTOR:g} x the radius "
                               "of the centre to take the brush normal from; expected a larger radius"))
    frame = frame_of(normal)
    local = rest[region.vertices] @ frame.T
    return Host(frame, local[:, :2], local[:, 2])


def band_of(positions: np.ndarray, faces: np.ndarray, region: Region) -> np.ndarray:
    """(V,) bool the band: the vertices outside the region within BAND radii of the centre, in
    the pieces of the mesh that hold its ring."""
    outside = np.ones(len(positions), bool)
    outside[region.vertices[~region.ring]] = False
    near = outside & (np.sqrt((positions ** 2).sum(axis=1)) <= BAND)
    labels = connected_pieces(len(positions), triangle_edges(faces), near)
    return near & np.isin(labels, labels[region.vertices[region.ring]])


def estimated_host(positions: np.ndarray, mesh_faces: np.ndarray, edges: np.ndarray, region: Region,
                   frame_of, fold: str, check_ring) -> Host:
    """The host at rest estimated from the band around the region (vdm_mitsuba.fitting.host);
    ``check_ring(fold)`` first: a ring that turns away from the band is a crossing when a larger
    radius has a ring at rest (a detail's flank), a fold when none has (the host curving away)."""
    index = np.full(len(positions), -1)
    index[region.vertices] = np.arange(len(region.vertices))
    faces = index[mesh_faces[region.faces]]
    edges = index[edges[np.isin(edges, region.vertices).all(axis=1)]]
    band = band_of(positions, mesh_faces, region)
    band_ring = np.isin(np.flatnonzero(band), region.vertices[region.ring])
    normals = vertex_normals(positions, mesh_faces[band[mesh_faces].all(axis=1)])[band]
    facing = normals.sum(axis=0)
    # the ring turns away from the band's own normal (a ring vertex with no triangle in the band, as
    # a remesh leaves some, has no normal of the band's and no say)
    ring_normals = normals[band_ring]
    folds = bool((ring_normals[(ring_normals != 0).any(axis=1)] @ facing <= 0).any())
    check_ring(fold if folds else None)  # a ring on a detail's flank turns away too: a crossing, if one is at rest
    if folds:
        raise InputError(fold)
    host = estimate_host(positions[region.vertices], faces, edges, region.ring, positions[band], band_ring,
                         normals, frame_of)
    # the faces at rest beside the ring must face the brush plane, or the host folds over it there
    beside = mesh_faces[band[mesh_faces].all(axis=1) & np.isin(mesh_faces, region.vertices[region.ring]).any(axis=1)]
    if beside.size and (signed_areas((positions @ host.frame[:2].T)[beside]) <= 0).any():
        raise InputError(fold)
    return host


def check_ring(positions: np.ndarray, rest: np.ndarray | None, faces: np.ndarray, border: np.ndarray,
               region: Region, config: PickConfig, normals: np.ndarray | None = None, fold=None) -> None:
    """InputError when the region's ring is not at rest (vdm_mitsuba.fitting.ring): a radius whose
    ring crosses the detail, said with the smallest radius whose ring stays at rest (``normals``
    (V, 3) the sculpt's vertex normals, without the base); ``fold`` (a line) instead where the ring
    folds, no larger radius has a ring at rest and the band lies near the host its outer part
    continues (ring.FOLDED: the host itself curves away; a ring on a detail's flank with no
    resting ring beyond it, as among other details, is a crossing). A selection's border is the
    artist's to choose, and is not checked."""
    if config.faces:
        return
    if rest is not None:
        moved = np.sqrt(((positions - rest) ** 2).sum(axis=1)) > MOVED
        if not moved[region.vertices[region.ring]].any():
            return
        # the pieces of moved surface the region holds end where the dab's radius did
        pieces = connected_pieces(len(moved), triangle_edges(faces), moved)
        touched = np.unique(pieces[region.vertices[moved[region.vertices]]])
        reach = float(np.sqrt((rest[np.isin(pieces, touched) & moved] ** 2).sum(axis=1)).max())
        larger = _round_up(reach * (1 + SETTLED) * config.radius)
        how = f"the sculpt moved the base's vertices on it up to {reach:.3g} radii out"
    else:
        band = band_of(positions, faces, region)
        misfit = band_misfit(positions[band], normals[band])
        if misfit <= CROSSED:
            return

        def at_rest(scale: float) -> bool | None:
            scaled = positions / scale
            grown = radius_region(faces, np.sqrt((scaled ** 2).sum(axis=1)), border, False)
            if border[grown.vertices].any():
                return None
            band = band_of(scaled, faces, grown)
            turned = normals[grown.vertices[grown.ring]] @ normals[band].sum(axis=0) <= 0  # as estimated_host's fold
            return not turned.any() and band_misfit(scaled[band], normals[band]) <= CROSSED

        larger = said_radius(at_rest, config.radius)
        how = f"the surface just outside it stands {misfit:.2g} radii off the host the band beyond continues"
        if larger is None and fold is not None and misfit <= FOLDED:
            raise InputError(fold)
    if larger is None:
        said = Words("no larger radius within the mesh has a ring at rest; pass ", hint("base", text="REST"),
                     " (the mesh before the detail)")
    else:
        said = Words("expected ", hint("radius", float(larger), larger), " or more, the smallest whose ring stays at "
                     "rest")
    raise InputError(Words(radius_given(config), f": the ring at that radius crosses the detail around at "
                           f"{_words(config.at)} ({how}); ", said))


def said_radius(at_rest, radius: float) -> str | None:
    """The radius a crossing names, as the CLI takes it (rounded up to 3 digits): the first whose
    ring ``resting_scale`` finds at rest, if at rest itself once rounded; the band's misfit swings
    about CROSSED as the band takes in other vertices, so a ring can be at rest alone among larger
    ones that are not, and past such a one the search goes on. None: none up to LARGEST x ``radius``."""
    start = 1.0
    while start <= LARGEST:
        found = resting_scale(lambda scale, start=start: at_rest(start * scale))
        if found is None:
            return None
        said = _round_up(start * found * radius)
        if at_rest(float(said) / radius):
            return said
        start = float(said) / radius
    return None


def _round_up(value: float) -> str:
    """``value`` rounded up to 3 significant digits, as the CLI takes it."""
    digits = 2 - int(np.floor(np.log10(abs(value))))
    return f"{np.ceil(value * 10 ** digits) / 10 ** digits:.{max(digits, 0)}f}"


# --- 4, 5. the bake and the report ---

def pick_brush(inputs: PickInputs, config: PickConfig) -> Picked:
    """The brush of ``config``'s pick from ``inputs`` (``read_inputs``). Raises InputError (one line
    naming the input) for a region that is not a disk, one that reaches the mesh's border without
    a base, and a host that folds over the brush plane within it."""
    centre, radius = np.asarray(config.at, np.float64), float(config.radius)
    mesh, base = inputs.mesh, inputs.base
    # 1. welded as the mesh at rest is (its seams coincide there), positions in radii from the centre
    welded = weld_sculpt(mesh, base) if inputs.welded is None else inputs.welded
    faces, first, edges, border = welded.faces, welded.first, welded.edges, welded.border
    positions = (np.asarray(mesh.vertices, np.float64)[first] - centre) / radius
    rest = None if base is None else (np.asarray(base.vertices, np.float64)[first] - centre) / radius
    # 2. the region
    reference = positions if rest is None else rest
    if inputs.faces is None:
        region = radius_region(faces, np.sqrt((reference ** 2).sum(axis=1)), border, rest is not None)
    else:
        polygons = np.arange(len(faces)) if mesh.polygons is None else mesh.polygons
        region = selected_region(faces, np.isin(polygons, inputs.faces))
    check_region(region, faces, border, rest is not None, config)
    # 3. the host at rest and the frame
    up_axis = inputs.auto_up if config.up_axis == "auto" else config.up_axis
    angle = np.deg2rad(config.angle)
    fold = Words(radius_given(config), f": the host folds over the brush plane within the region around at "
                 f"{_words(config.at)} (it curves away more than the view can see); expected a smaller radius or "
                 "another view")

    def frame_of(normal):
        return brush_frame(normal, *screen_axes(config.view, up_axis, normal)[1:], angle)

    if rest is None:
        host = estimated_host(positions, faces, edges, region, frame_of, fold,
                              lambda fold: check_ring(positions, None, faces, border, region, config, welded.normals,
                                                      fold))
    else:
        check_ring(positions, rest, faces, border, region, config)
        host = known_host(rest, faces, region, frame_of)
    view = screen_axes(config.view, up_axis, host.frame[2])[0]
    # 4. the bake: the sculpt in the frame, less the host's height; the ring exactly at rest
    sub_faces = np.searchsorted(region.vertices, faces[region.faces])
    flattened = positions[region.vertices] @ host.frame.T
    flattened[:, 2] -= host.height
    flattened[region.ring] = np.concatenate([host.plane[region.ring], np.zeros((int(region.ring.sum()), 1))], 1)
    uvs = (host.plane + 1) / 2
    if (signed_areas(uvs[sub_faces]) < -1e-12).any():
        raise InputError(fold)
    try:
        pixel, surface = bake_points(flattened, sub_faces, uvs, config.resolution, cover=False)
    except UVError:
        raise InputError(fold) from None
    vdm = zero_border(points_to_vdm(pixel, surface, config.resolution))
    # 5. the report
    covered = np.zeros(config.resolution ** 2, bool)
    covered[pixel] = True
    distance = symmetric_surface_distance((vdm_to_vertices(vdm), grid_faces(config.resolution)),
                                          (flattened, sub_faces), covered, ~region.ring, REPORT_SAMPLES)
    line = frame_line(centre, radius, host.frame, view, up_axis)
    on_host = np.concatenate([host.plane, host.height[:, None]], 1) @ host.frame
    return Picked(vdm, host.frame, view, up_axis, line, "estimated" if rest is None else "base",
                  float(np.abs(host.height).max()), worst_stretch(flattened, sub_faces, uvs),
                  {"mean": distance["mean"], "max": distance["max"]}, (region.vertices, centre + radius * on_host))


def frame_line(centre: np.ndarray, radius: float, frame: np.ndarray, view: str, up_axis: str) -> str:
    """The brush frame in one line, in the file's axes."""
    shown = view if view in VIEWS or view == "auto" else f"({view})"
    return (f"centre ({_vector(centre)}), normal ({_vector(frame[2])}), brush X ({_vector(frame[0])}), "
            f"Y ({_vector(frame[1])}) in the file's axes ({up_axis.replace('NEGATIVE_', '-')} up, view {shown}), "
            f"1 radius = {radius:.4g} unit{'' if radius == 1 else 's'}")


def _vector(values) -> str:
    return ", ".join(f"{float(v) + 0.0:.4g}" if abs(v) > 5e-5 else "0" for v in values)


def _words(point) -> str:
    """A point as the CLI's --at takes it: X Y Z."""
    return " ".join(f"{float(c):g}" for c in point)
