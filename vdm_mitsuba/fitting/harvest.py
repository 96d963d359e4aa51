"""``harvest``: every detail of a sculpt picked as a brush, and the brushes written as a library.

A detail is a connected piece of the surface standing off the host at rest. Each becomes one
``pick`` (vdm_mitsuba.fitting.pick), whose settings (``[pick]``: at, radius, view, angle) are
the brush's TOML, so that ``pick --config NAME.toml`` remakes it byte for byte. In phases:

1. read: the sculpt and the base (pick's reader and checks), welded once for every detail and
   every pick (vdm_mitsuba.fitting.pick.Welded);
2. what stands off the host: with the base, the vertices the sculpt moved more than LIFTED;
   without it, those that curve more than a host at the --max-radius scale does (``curved_pieces``);
3. the footprints: their connected pieces (pieces that touch are one), and pieces whose enclosing
   circles overlap joined (a detail's top and the hollow round its foot; two details in one
   brush's region); each a detail when its height is at least DETAIL of its radius and its radius
   within --min-radius .. --max-radius;
4. each footprint's brush: the centre on the host at rest under the middle of the footprint's
   enclosing circle, in the plane of the host's normal; the radius that circle's times MARGIN (a
   dab moves only the vertices within its radius, so the ring just past the footprint is at
   rest; pick says when it is not, and CLEAR x the radius it names is taken); the view pick's
   auto one (the numpad view looking most directly along the host normal), angle 0, so brush +Y
   is that view's screen up turned onto the surface (stamp.brush_frame);
5. written per brush NAME.exr, NAME.toml, NAME.png (names: the sculpt's file stem and a number,
   largest first), and for the folder the library (STEM.blend, catalog STEM), a contact sheet and
   an index (index.json, index.md).
"""
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..config import HarvestConfig, PickConfig, RunConfig
from ..errors import InputError
from ..meshes import connected_pieces, vertex_normals
from ..stamp import area_normal
from ..wording import Words, named
from .pick import PickInputs, Welded, auto_up, read_sculpt_and_base, weld_sculpt
from .ring import tangent_frame

LIFTED = 1e-5  # of the mesh's bounding diagonal: a vertex moved this far off the host is displaced
DETAIL = 0.01  # radii: a footprint whose highest vertex stands less off the host is not a detail
MARGIN = 1.05  # the brush radius over the footprint's enclosing circle's
DIAGONAL_SHARE = 0.25  # --max-radius 0: this share of the mesh's bounding diagonal
# Without the base: a vertex curving more than CURVED / --max-radius (1 / mesh units) is part of a
# detail's core; a core of fewer than CORE vertices is the tessellation's noise; the surface from
# SKIRT to 2 SKIRT x the cores' circle is the host the centre is lifted onto. A detail's skirt
# curves less than its core, so its first radius is often short of it: pick then names the
# smallest radius whose ring is at rest, and the brush is picked at CLEAR x that one (a ring just
# at rest lies where the skirt is below pick's threshold, not at 0).
CURVED, CORE, SKIRT, CLEAR = 2.0, 10, 1.5, 1.25
CROP = 1.5  # brush radii: a round trip stamps and measures the surface within this of the centre


class Detail(NamedTuple):
    """A detail found: its name, centre ``at`` (3,) on the host (mesh units), brush ``radius``
    (mesh units), ``height`` (its highest vertex off the host, radii) and ``vertices`` (its
    footprint's count)."""

    name: str
    at: tuple
    radius: float
    height: float
    vertices: int


class Harvested(NamedTuple):
    """A detail and its brush (vdm_mitsuba.brush.Brush, ``info`` as pick's)."""

    detail: Detail
    brush: object


def read_sculpt(config: HarvestConfig, given: dict | None = None) -> PickInputs:
    """The sculpt and base ``config`` names (or ``given`` in memory: 'mesh', 'base' pairs), checked
    as pick checks them; InputError, one line naming the input."""
    mesh, base = read_sculpt_and_base(config, given or {}, "harvest")
    return PickInputs(mesh, base, None, auto_up(config.mesh))


class Sculpt(NamedTuple):
    """The sculpt welded once for every detail and every pick (vdm_mitsuba.fitting.pick.Welded):
    ``welded``, ``sculpt`` (V, 3) the welded positions, ``rest`` (V, 3) the base's or None,
    ``diagonal`` the bounding box's (mesh units)."""

    welded: Welded
    sculpt: np.ndarray
    rest: np.ndarray | None
    diagonal: float

    @property
    def faces(self) -> np.ndarray:
        return self.welded.faces

    @property
    def edges(self) -> np.ndarray:
        return self.welded.edges


def welded_sculpt(inputs: PickInputs) -> Sculpt:
    """The sculpt welded as the mesh at rest is (pick's weld, made once: its picks reuse it)."""
    welded = weld_sculpt(inputs.mesh, inputs.base) if inputs.welded is None else inputs.welded
    sculpt = np.asarray(inputs.mesh.vertices, np.float64)[welded.first]
    rest = None if inputs.base is None else np.asarray(inputs.base.vertices, np.float64)[welded.first]
    return Sculpt(welded, sculpt, rest, float(np.linalg.norm(sculpt.max(axis=0) - sculpt.min(axis=0))))


def find_details(inputs: PickInputs, config: HarvestConfig, stem: str) -> tuple[list, float, Sculpt]:
    """The details of the sculpt (``Detail``, largest first, named STEM_01, ...), the threshold a
    vertex stood off by (mesh units; without the base, the curvature, 1 / mesh units) and the
    welded sculpt."""
    mesh = welded_sculpt(inputs)
    largest = config.max_radius or DIAGONAL_SHARE * mesh.diagonal
    if mesh.rest is None:
        pieces, displaced, threshold = curved_pieces(mesh, largest)
        host, lift = mesh.sculpt, None
    else:
        lift = np.sqrt(((mesh.sculpt - mesh.rest) ** 2).sum(axis=1))
        threshold = LIFTED * mesh.diagonal
        displaced = lift > threshold
        pieces = connected_pieces(len(lift), mesh.edges, displaced)
        host = mesh.rest
    normals = mesh.welded.normals if mesh.rest is None else vertex_normals(host, mesh.faces)
    footprints = [np.flatnonzero(pieces == label) for label in np.unique(pieces[displaced])]
    least = CORE if mesh.rest is None else 1  # a moved vertex is the sculpt's; a curved one may be noise
    footprints = merged([members for members in footprints if len(members) >= least], host, normals)
    found = []
    for members in footprints:
        at, radius, normal = footprint_circle(host[members], normals[members])
        if mesh.rest is None:  # the footprint's normal is the detail's: the host's is its surroundings'
            around = np.sqrt(((host - at) ** 2).sum(axis=1)) / radius
            band = (around >= SKIRT) & (around <= 2 * SKIRT) & (normals @ normal > 0)
            if band.any():
                facing = normals[band].sum(axis=0)
                at, radius, normal = footprint_circle(host[members], normals[members],
                                                      facing / np.linalg.norm(facing))
            at, height = on_host(mesh, members, at, radius, normal)
        else:
            height = float(lift[members].max())
        if radius <= 0:  # a lone vertex moved: no surface to make a brush of
            continue
        height /= radius
        if height < DETAIL or radius < config.min_radius or radius > largest:
            continue
        found.append((radius, at, height, len(members)))
    found.sort(key=lambda item: -item[0])
    return ([Detail(f"{stem}_{k + 1:02d}", tuple(float(c) for c in at), float(radius), height, count)
             for k, (radius, at, height, count) in enumerate(found)], threshold, mesh)


def footprint_circle(points: np.ndarray, normals: np.ndarray, normal: np.ndarray | None = None):
    """(at (3,), radius, normal (3,)) of a footprint's brush: ``points`` (P, 3) its vertices (at rest
    when the base is known), ``normals`` (P, 3) theirs; the circle enclosing them in the plane of
    ``normal`` (default: their area normal) by Badoiu and Clarkson's iteration (within 1 %), its
    middle lifted along the normal to the point nearest it across, the radius MARGIN x the circle's."""
    if normal is None:
        normal = area_normal(points, normals, points.mean(axis=0), np.inf)
    if normal is None:
        normal = normals.sum(axis=0) / np.linalg.norm(normals.sum(axis=0))
    plane = tangent_frame(normal)[:2]
    flat = points @ plane.T
    middle = flat.mean(axis=0)
    for step in range(1, 200):  # towards the farthest point by 1 / (step + 1): the enclosing circle's middle
        far = flat[np.argmax(((flat - middle) ** 2).sum(axis=1))]
        middle = middle + (far - middle) / (step + 1)
    across = ((flat - middle) ** 2).sum(axis=1)
    facing = normals @ normal > 0  # not an overhang's underside
    nearest = int(np.argmin(np.where(facing, across, np.inf))) if facing.any() else int(np.argmin(across))
    at = middle @ plane + normal * float(points[nearest] @ normal)
    return at, MARGIN * float(np.sqrt(across.max())), normal


def curved_pieces(mesh: Sculpt, largest: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Without the base, where the surface curves more than a host at the ``largest`` scale does:
    (V,) piece labels, (V,) bool the vertices that curve so, the curvature threshold (1 / mesh
    units). The curvature at a vertex is 2 |d.n| / e^2 (d: the vertex less its neighbours' mean,
    e^2 the mean of its edges' squares: 1 / R on a sphere of radius R), averaged over its
    neighbours twice, so the tessellation's own noise cancels. A detail's top and the hollow
    round its foot curve so; its flanks, between them, need not (their pieces are merged)."""
    from .mapping import uniform_laplacian

    laplacian = uniform_laplacian(mesh.edges, len(mesh.sculpt))
    degree = laplacian.diagonal()
    offset = (laplacian @ mesh.sculpt) / np.maximum(degree, 1)[:, None]
    sides = mesh.sculpt[mesh.edges[:, 0]] - mesh.sculpt[mesh.edges[:, 1]]
    squares = np.bincount(mesh.edges.ravel(), np.repeat((sides ** 2).sum(axis=1), 2), len(degree))
    squares /= np.maximum(np.bincount(mesh.edges.ravel(), minlength=len(degree)), 1)
    normals = mesh.welded.normals
    curvature = 2 * np.abs((offset * normals).sum(axis=1)) / np.maximum(squares, 1e-30)
    for _ in range(2):  # each vertex halfway to its neighbours' mean, (deg k - L k) / deg
        curvature = (curvature + (degree * curvature - laplacian @ curvature) / np.maximum(degree, 1)) / 2
    threshold = CURVED / largest
    curved = curvature > threshold
    return connected_pieces(len(curved), mesh.edges, curved), curved, threshold


def merged(footprints: list, host: np.ndarray, normals: np.ndarray) -> list:
    """The footprints with those whose enclosing circles overlap joined, until none do (a detail's top
    and the hollow round its foot; two details whose cores are apart stay two)."""
    footprints = list(footprints)
    circles = [footprint_circle(host[members], normals[members]) for members in footprints]
    k = 0
    while k < len(footprints):
        (a, ra, _) = circles[k]
        other = next((j for j in range(len(footprints)) if j != k
                      and np.linalg.norm(a - circles[j][0]) < (ra + circles[j][1]) / MARGIN), None)
        if other is None:
            k += 1
            continue
        low, high = sorted((k, other))
        joined = np.union1d(footprints[low], footprints.pop(high))
        circles.pop(high)
        footprints[low], circles[low] = joined, footprint_circle(host[joined], normals[joined])
        k = 0  # the joined circle is larger: checked again against every other
    return footprints


def on_host(mesh: Sculpt, members: np.ndarray, at: np.ndarray, radius: float, normal: np.ndarray):
    """(at (3,), height) without the base: the circle's middle ``at`` moved along ``normal`` onto the
    host the surface around the footprint continues (the thin-plate fill through it from SKIRT to
    2 SKIRT x ``radius``: vdm_mitsuba.fitting.heights), and the footprint's highest point above it."""
    from .heights import HeightFill, choose_quadric
    from .host import FACING
    from .ring import POINTS, every

    frame = tangent_frame(normal)
    local = (mesh.sculpt - at) @ frame.T
    across = np.sqrt((local[:, :2] ** 2).sum(axis=1)) / radius
    facing = mesh.welded.normals @ normal >= FACING  # not the far side of a closed mesh
    band = every(np.flatnonzero((across >= SKIRT) & (across <= 2 * SKIRT) & facing), POINTS)
    if len(band) < 10:
        return at, float(local[members, 2].max())
    scaled = local / (SKIRT * radius)  # the band from 1 to 2, as pick's band is in radii (choose_quadric's scale)
    fill = HeightFill.through(scaled[band, :2], scaled[band, 2], choose_quadric(scaled[band, :2], scaled[band, 2]))
    lifted = at + normal * SKIRT * radius * float(fill.at(np.zeros((1, 2)))[0])
    return lifted, SKIRT * radius * float((scaled[members, 2] - fill.at(scaled[members, :2])).max())


def pick_detail(inputs: PickInputs, config: HarvestConfig, detail: Detail):
    """The brush of ``detail``, as ``pick`` with its settings makes it; a ring pick says crosses the
    detail grows the radius to CLEAR x the one it names (at most twice)."""
    from ..runs.folder import RunFolder
    from .run import pick_from_config

    radius = detail.radius
    for _ in range(3):
        pick = PickConfig(mesh=config.mesh, at=detail.at, radius=radius, base=config.base,
                          resolution=config.resolution, up_axis=config.up_axis)
        try:
            return pick_from_config(RunConfig(pick=pick), RunFolder(), inputs), radius
        except InputError as err:
            larger = _named_radius(err)
            if larger is None:
                raise
            radius = CLEAR * larger
    return pick_from_config(RunConfig(pick=pick), RunFolder(), inputs), radius


def _named_radius(err: InputError) -> float | None:
    """The radius a crossing refusal names (its hint), or None for another refusal."""
    return next((float(h.value) for h in err.hints if h.keyword == "radius"), None)


def harvest_brushes(inputs: PickInputs, config: HarvestConfig, stem: str, say=print) -> tuple[list, float]:
    """(every detail's ``Harvested``, the threshold in mesh units); nothing written. A detail whose
    pick is refused is left out, ``say`` given the line why. ``inputs`` welded once (``welded``), so
    that every pick reuses the weld, its border and normals."""
    details, threshold, mesh = find_details(inputs, config, stem)
    if mesh.rest is None:
        scale = (f"--max-radius {config.max_radius:g}" if config.max_radius else
                 f"{DIAGONAL_SHARE:g} of the mesh's bounding diagonal, {DIAGONAL_SHARE * mesh.diagonal:.4g} units; "
                 "--max-radius sets it")
        say(f"host at rest estimated: the details are what curves more than a host at the scale {scale}")
    harvested, refused = [], []
    for detail in details:
        try:
            brush, radius = pick_detail(inputs, config, detail)
        except InputError as err:  # that detail's pick is refused (a fold, no band): the others stand
            refused.append(f"the detail at ({', '.join(f'{c:.4g}' for c in detail.at)}), radius {detail.radius:.4g}: "
                           f"{err}")
            continue
        harvested.append(Harvested(detail._replace(radius=radius), brush))
    if refused and not harvested:  # a closed mesh whose details leave no band round them, say
        raise InputError(f"{config.mesh or 'the sculpt'}: none of the {len(refused)} details found could be picked "
                         f"({refused[0]})", "mesh")
    for line in refused:
        say(f"left out {line}")
    harvested.sort(key=lambda item: -item.detail.radius)  # numbered by the radius picked, which pick may grow
    return [Harvested(item.detail._replace(name=f"{stem}_{k + 1:02d}"), item.brush)
            for k, item in enumerate(harvested)], threshold


def harvest_from_config(config: RunConfig, out: Path | None, inputs: PickInputs, say) -> list:
    """``harvest`` for a resolved config, its sculpt as ``read_sculpt`` read it: the details found
    and picked, written into folder ``out`` (checked by ``check_folder``; None writes nothing),
    ``say`` called with a line per brush written, or the line that no detail was found."""
    stem = Path(config.harvest.mesh).stem or "sculpt"
    if inputs.welded is None:  # welded once: every detail's pick and round trip reuse it
        inputs = inputs._replace(welded=weld_sculpt(inputs.mesh, inputs.base))
    harvested, threshold = harvest_brushes(inputs, config.harvest, stem, say)
    if not harvested:
        say(threshold_words(config.harvest, threshold))
    elif out is not None:
        write_folder(harvested, inputs, config.harvest, out, stem, say)
    return harvested


def threshold_words(config: HarvestConfig, threshold: float):
    """The line for a sculpt with no detail: the thresholds it was looked at with."""
    how = (f"stands off the host at rest by more than {threshold:.3g} units" if config.base else
           f"curves more than {threshold:.3g} / unit (the host's scale: --max-radius)")
    return f"{config.mesh or 'the sculpt'}: no detail {how} with a height of at least {DETAIL:g} of its radius; " \
           "nothing written"

def round_trip(mesh: Sculpt, harvested: Harvested) -> dict:
    """``stamped_back`` on the host at rest: the base's, else the one the brush's pick estimated under
    its region (the sculpt elsewhere), over the triangles near the brush only (a dab moves nothing
    past its radius, and takes its normal within half of it)."""
    if mesh.rest is None:
        rest = mesh.sculpt.copy()
        region, on_host = harvested.brush.info["rest"]
        rest[region] = on_host
    else:
        rest = mesh.rest
    near = np.sqrt(((rest - harvested.detail.at) ** 2).sum(axis=1)) < CROP * harvested.detail.radius
    used, faces = np.unique(mesh.faces[near[mesh.faces].any(axis=1)], return_inverse=True)
    return stamped_back(rest[used], faces.reshape(-1, 3), mesh.sculpt[used], harvested)


def stamped_back(rest: np.ndarray, faces: np.ndarray, sculpt: np.ndarray, harvested: Harvested) -> dict:
    """The brush stamped where it was found (centre, radius, view) on the host at ``rest`` (V, 3),
    against the ``sculpt`` (V, 3) (``faces`` (F, 3) over both): the symmetric surface distance
    (mean, max; radii of the brush) over the vertices within its radius that either moves (another
    detail's lie outside it)."""
    from ..meshes import symmetric_surface_distance
    from ..stamp import Dab, screen_axes, stamp

    brush, detail = harvested.brush, harvested.detail
    rest, sculpt = np.asarray(rest, np.float64), np.asarray(sculpt, np.float64)
    axes = screen_axes(brush.config.pick.view, brush.config.pick.up_axis, brush.info["axes"][2])[1:]
    back, _ = stamp(rest, faces, brush.vdm, [Dab(detail.at, detail.radius)], axes)
    near = np.sqrt(((rest - detail.at) ** 2).sum(axis=1)) < detail.radius
    moved = [near & (np.sqrt(((mesh - rest) ** 2).sum(axis=1)) > 0) for mesh in (back, sculpt)]
    found = symmetric_surface_distance((back, faces), (sculpt, faces), *moved)
    return {"mean": found["mean"] / detail.radius, "max": found["max"] / detail.radius}


def check_folder(out) -> Path:
    """``out`` as a Path when it is a new or empty folder and real Blender is here to write the library
    (vdm_mitsuba.assets.library: the application the extension runs in, or a Python with bpy); else
    InputError, before any work."""
    from ..assets.library import library_blender

    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(Words(named("out", str(out)), ": expected a new or empty folder for the brushes"))
    library_blender()
    return out


def write_folder(harvested: list, inputs: PickInputs, config: HarvestConfig, out: Path, stem: str, say) -> list:
    """Writes each brush (NAME.exr, .toml, .png), the contact sheet, the index and the library into
    ``out`` (a folder not there yet, or empty), all of it first into a folder beside it, so that a
    failure leaves nothing; ``say(line)`` as each brush is written. The previews and the sheet only
    where VTK can render them (not in the Blender extension's runs, which draw their own thumbnails).
    Returns the index's rows."""
    import json
    import os
    import shutil

    from ..assets.library import write_library
    from ..brush import Brush
    from ..exchange.images import write_png
    from ..exchange.meshes import write_ply
    from ..preview import can_render, contact_sheet
    from ..runs.folder import RunFolder
    from ..vdm import resample
    from .run import PICK_PREVIEW, save_pick

    out = check_folder(out)
    partial = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    try:
        arrays = {}  # meshes given as arrays are written into the folder, so that each TOML repeats its pick
        for keyword, name, given in (("mesh", "sculpt.ply", inputs.mesh), ("base", "sculpt.base.ply", inputs.base)):
            if given is not None and not getattr(config, keyword):
                write_ply(partial / name, given.vertices, given.faces)
                arrays[keyword] = str(out.resolve() / name)
        config = replace(config, **arrays)
        mesh = welded_sculpt(inputs)
        rows, sheets, renders = [], [], can_render()
        for item in harvested:
            detail, brush = item
            brush.config = replace(brush.config, pick=replace(brush.config.pick, **arrays))
            save_pick(brush, RunFolder(partial / f"{detail.name}.exr"))
            trip = round_trip(mesh, item)
            rows.append({"name": detail.name, "at": list(detail.at), "radius": detail.radius,
                         "height": detail.height, "view": brush.config.pick.view,
                         "distance": brush.info["distance"], "round_trip": trip})
            if renders:
                small = Brush(resample(brush.vdm, min(brush.resolution, PICK_PREVIEW)))
                sheets.append(small.preview(views=1, columns=1)[None])
            host = "" if inputs.base is not None else " on the host estimated"
            trip_words = (f"; stamped back where found{host}, {trip['mean']:.4f} / {trip['max']:.4f} radii "
                          "from the sculpt")
            written = ".toml and .png" if renders else ".toml"
            say(f"wrote {out / detail.name}.exr, {written}: at ({', '.join(f'{c:.4g}' for c in detail.at)}), "
                f"radius {detail.radius:.4g}, {detail.height:.3g} radii high, view {brush.config.pick.view}"
                f"{trip_words}")
        if renders:
            write_png(partial / "contact_sheet.png", contact_sheet(np.concatenate(sheets), min(4, len(sheets))))
        (partial / "index.json").write_text(json.dumps({"sculpt": config.mesh, "base": config.base,
                                                        "brushes": rows}, indent=1))
        (partial / "index.md").write_text(index_table(rows))
        if out.exists():
            out.rmdir()
        partial.rename(out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    try:
        write_library([out / f"{row['name']}.exr" for row in rows], out / f"{stem}.blend", catalog=stem,
                      resolution=library_resolution(config.resolution))
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)  # nothing half written
        raise
    return rows


def library_resolution(resolution: int) -> int | None:
    """The brushes' size in the library: as picked (None) when it is one Blender's VDM baker writes
    (a power of two from 128 to 2048, as export requires), else the nearest such."""
    nearest = int(2 ** np.clip(np.round(np.log2(resolution)), 7, 11))
    return None if nearest == resolution else nearest


def index_table(rows: list) -> str:
    """The index as a Markdown table: name, centre, radius, height, the pick's and the round trip's distances."""
    lines = ["| brush | centre | radius | height (radii) | pick distance mean / max | round trip mean / max |",
             "| --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        trip = row["round_trip"]
        lines.append(f"| {row['name']} | ({', '.join(f'{c:.4g}' for c in row['at'])}) | {row['radius']:.4g} | "
                     f"{row['height']:.3g} | {row['distance']['mean']:.4f} / {row['distance']['max']:.4f} | "
                     f"{trip['mean']:.4f} / {trip['max']:.4f} |")
    return "\n".join(lines) + "\n"
