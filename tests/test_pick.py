"""``pick``: the inverse of ``stamp`` (which equals Blender's dab, SPEC section 7) on curved hosts,
with the host at rest given and estimated; the round trip; invariance; a flat sculpt against
``fit``; a selection's faces; every refusal, by its line; ``pick --config`` bit for bit."""
import functools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapes

import vdm_mitsuba as vm
from vdm_mitsuba.cli import main
from vdm_mitsuba.exchange.meshes import read_mesh_file, write_mesh
from vdm_mitsuba.fitting.targets import displaced_pixels
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import symmetric_surface_distance
from vdm_mitsuba.stamp import Dab, stamp
from vdm_mitsuba.vdm import at_radius, pixel_positions, zero_border

RESOLUTION = 64
BUMP = shapes.leaning_bump(RESOLUTION, twist=-0.2, radius=0.7)  # sheared: its top leans 0.3 radii and twists
MEAN, MAX = 0.003, 0.02  # the bounds without the base, radii (symmetric surface distance)
ROUND_TRIP = 0.002, 0.02


@functools.cache
def host(name: str):
    """(vertices, faces) of the analytic hosts, sizes in brush radii: radius 1 = one brush radius."""
    kind, radius = name.split()
    if kind == "sphere":
        return shapes.sphere(float(radius), 6)
    return shapes.cylinder(float(radius))


def on_host(name: str, tilt: float) -> np.ndarray:
    """The point ``tilt`` radians round the host from its top (towards +X), a little along a cylinder."""
    radius = float(name.split()[1])
    return np.array([radius * np.sin(tilt), 0.2 if name.startswith("cylinder") else 0.0, radius * np.cos(tilt)])


def brush_distance(a: np.ndarray, b: np.ndarray, scale: float = 1.0) -> dict:
    """Symmetric surface distance of two brushes' displaced planes over their displaced regions, in
    radii of ``b``; ``a`` picked at ``scale`` x ``b``'s radius is compared with ``b`` as that larger
    brush holds it (vdm.at_radius)."""
    if scale != 1.0:
        b = at_radius(b, scale, len(a))
    a_mesh, b_mesh = (scale * vdm_to_vertices(a), grid_faces(len(a))), (scale * vdm_to_vertices(b), grid_faces(len(b)))
    return symmetric_surface_distance(a_mesh, b_mesh, displaced_pixels(a), displaced_pixels(b))


def linear_oracle(rest: np.ndarray, sculpt: np.ndarray, faces: np.ndarray, centre, frame: np.ndarray,
                  resolution: int) -> np.ndarray:
    """The exact inverse written out triangle by triangle (SPEC section 7): each rest vertex B within
    the radius 1 of ``centre`` at q = (B - c).(X, Y), holding (S - B).(X, Y, n), the others 0; each
    pixel centre takes its value from the first triangle with a corner inside that holds it."""
    rest, sculpt = np.asarray(rest, np.float64), np.asarray(sculpt, np.float64)
    inside = np.linalg.norm(rest - centre, axis=1) < 1
    values = np.where(inside[:, None], (sculpt - rest) @ frame.T, 0.0)
    q = (rest - centre) @ frame[:2].T
    centres = pixel_positions(resolution)  # (R, R, 2), row 0 at +Y
    out, done = np.zeros((resolution, resolution, 3)), np.zeros((resolution, resolution), bool)
    for triangle in np.asarray(faces, np.int64)[inside[faces].any(axis=1)]:
        a, b, c = q[triangle]
        lo, hi = q[triangle].min(axis=0), q[triangle].max(axis=0)
        cols = np.arange(max(int((lo[0] + 1) * resolution / 2 - 1), 0), min(int((hi[0] + 1) * resolution / 2 + 1),
                                                                                resolution - 1) + 1)
        rows = np.arange(max(int((1 - hi[1]) * resolution / 2 - 1), 0), min(int((1 - lo[1]) * resolution / 2 + 1),
                                                                                resolution - 1) + 1)
        p = centres[rows[:, None], cols[None, :]]  # (r, c, 2)
        twice = (b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0]
        w1 = ((p - a)[..., 0] * (c - a)[1] - (p - a)[..., 1] * (c - a)[0]) / twice
        w2 = ((b - a)[0] * (p - a)[..., 1] - (b - a)[1] * (p - a)[..., 0]) / twice
        hit = (w1 >= -1e-9) & (w2 >= -1e-9) & (w1 + w2 <= 1 + 1e-9) & ~done[rows[:, None], cols[None, :]]
        r, k = np.nonzero(hit)
        weights = np.stack([1 - w1[r, k] - w2[r, k], w1[r, k], w2[r, k]], axis=-1)
        out[rows[r], cols[k]] = weights @ values[triangle]
        done[rows[r], cols[k]] = True
    return zero_border(out.astype(np.float32))


CASES = [(name, tilt) for name in ("sphere 4", "sphere 2", "cylinder 2", "cylinder 1.2") for tilt in (0.0, 0.35)]


@pytest.mark.parametrize("name, tilt", CASES)
def test_a_sheared_bump_stamped_on_a_curved_host_is_picked_back(name, tilt):
    """With the base: stamp's frame, and the dabbed VDM linear between the rest vertices (the bake's
    floor) to float32. Without it: the issue's bounds, and the round trip: the brush stamped on the
    host at rest gives back the sculpt."""
    rest, faces = host(name)
    at = on_host(name, tilt)
    sculpt, frames = stamp(rest, faces, BUMP, [Dab(tuple(at), 1.0)])
    known = vm.pick((sculpt, faces), at=at, radius=1.0, base=(rest, faces), resolution=RESOLUTION, view="top")
    np.testing.assert_allclose(known.info["axes"], frames[0], atol=1e-9)
    assert known.info["host"] == "base"
    oracle = linear_oracle(rest, sculpt, faces, at, frames[0], RESOLUTION)
    assert np.abs(known.vdm - oracle).max() < 2e-6
    estimated = vm.pick((sculpt, faces), at=at, radius=1.0, resolution=RESOLUTION, view="top")
    assert estimated.info["host"] == "estimated"
    distance = brush_distance(estimated.vdm, BUMP)
    assert distance["mean"] < MEAN and distance["max"] < MAX, distance
    back, _ = stamp(rest, faces, estimated.vdm, [Dab(tuple(at), 1.0)])
    moved = np.linalg.norm(sculpt - rest, axis=1) > 1e-6
    trip = symmetric_surface_distance((back, faces), (sculpt, faces), moved, moved)
    assert trip["mean"] < ROUND_TRIP[0] and trip["max"] < ROUND_TRIP[1], trip


@functools.cache
def off_axis_sculpt():
    """The bump dabbed 0.35 radians down the sphere of radius 4: (sculpt, faces, centre)."""
    rest, faces = host("sphere 4")
    at = on_host("sphere 4", 0.35)
    return stamp(rest, faces, BUMP, [Dab(tuple(at), 1.0)])[0], faces, at


@functools.cache
def off_axis_pick():
    sculpt, faces, at = off_axis_sculpt()
    return vm.pick((sculpt, faces), at=at, radius=1.0, resolution=RESOLUTION).vdm


def test_the_sculpt_moved_and_scaled_gives_the_same_brush():
    sculpt, faces, at = off_axis_sculpt()
    shift, scale = np.array([3.0, -1.5, 7.0]), 2.5
    moved = vm.pick((sculpt * scale + shift, faces), at=at * scale + shift, radius=scale, resolution=RESOLUTION)
    np.testing.assert_allclose(moved.vdm, off_axis_pick(), atol=1e-5)


def test_turned_about_the_view_axis_and_picked_at_the_matching_angle_the_same_brush():
    sculpt, faces, at = off_axis_sculpt()
    turn = np.radians(30.0)
    about_z = np.array([[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]])
    turned = (sculpt - at) @ about_z.T + at  # about the top view's axis through the centre
    brush = vm.pick((turned, faces), at=at, radius=1.0, view="top", angle=30.0, resolution=RESOLUTION)
    np.testing.assert_allclose(brush.vdm, off_axis_pick(), atol=1e-5)
    assert np.abs(vm.pick((turned, faces), at=at, radius=1.0, resolution=RESOLUTION).vdm - off_axis_pick()).max() > 0.05


def flat_plane(half: float, resolution: int = RESOLUTION) -> tuple[np.ndarray, np.ndarray]:
    """A grid plane on z = 0 over [-half, half]^2 whose vertices sit on the VDM's pixel centres."""
    from vdm_mitsuba.grid import grid_faces as faces_of

    spacing = 2 / resolution
    steps = int(np.ceil((half - spacing / 2) / spacing))
    c = spacing / 2 + spacing * np.arange(-steps - 1, steps + 1)
    y, x = np.meshgrid(c[::-1], c, indexing="ij")
    return np.stack([x, y, np.zeros_like(x)], axis=-1).reshape(-1, 3).astype(np.float32), faces_of(len(c))


def test_an_l_shaped_detail_comes_out_unmirrored_from_a_y_up_obj(tmp_path):
    """Dabbed in Blender's top view on a Z-up plane, exported as Blender's OBJ exporter writes it
    ((x, y, z) -> (x, z, -y)), picked in the top view: the L itself, not its mirror."""
    l_vdm = shapes.l_shape(RESOLUTION)
    rest, faces = flat_plane(2.0)
    sculpt, _ = stamp(rest, faces, l_vdm, [Dab((0.0, 0.0, 0.0), 1.0)])
    write_mesh(tmp_path / "l.obj", sculpt[:, [0, 2, 1]] * [1, 1, -1], faces)
    brush = vm.pick(str(tmp_path / "l.obj"), at=(0, 0, 0), radius=1.0, resolution=RESOLUTION)
    assert brush.info["view"] == "top" and brush.config.pick.up_axis == "Y"
    assert brush_distance(brush.vdm, l_vdm)["max"] < 0.01
    assert brush_distance(brush.vdm, l_vdm[:, ::-1] * [-1, 1, 1])["max"] > 0.2  # mirrored left to right


def test_a_flat_sculpt_gives_fits_result():
    """The grid's vertices on the pixel centres: fit's computed map of the middle 2 x 2 radii and
    pick's host (flat) and map both bake each vertex's displacement into its pixel."""
    rest, faces = flat_plane(1.9)
    sculpt, _ = stamp(rest, faces, BUMP, [Dab((0.0, 0.0, 0.0), 1.0)])
    middle = np.abs(rest[:, :2]).max(axis=1) < 1  # 64 x 64 vertices, rows from +Y as the VDM's
    fitted = vm.fit((sculpt[middle], grid_faces(RESOLUTION)), resolution=RESOLUTION)
    assert fitted.info["method"] == "parameterise"
    picked = vm.pick((sculpt, faces), at=(0, 0, 0), radius=1.0, resolution=RESOLUTION)
    assert picked.info["sag"] == 0.0
    np.testing.assert_allclose(picked.vdm, fitted.vdm, atol=1e-6)


def quad_plane_obj(path: Path, sculpt: np.ndarray, count: int) -> None:
    """An OBJ of a ``count`` x ``count`` vertex grid (rows from +Y) in quads, as Blender writes a
    sculpted grid: face k is quad k, rows then columns."""
    k = np.arange(count * count).reshape(count, count) + 1  # OBJ counts from 1
    quads = np.stack([k[1:, :-1], k[1:, 1:], k[:-1, 1:], k[:-1, :-1]], axis=-1).reshape(-1, 4)  # counter-clockwise
    path.write_text("".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in sculpt)
                    + "".join(f"f {a} {b} {c} {d}\n" for a, b, c, d in quads))


def test_a_selection_names_the_files_polygons_and_picks_their_piece(tmp_path):
    """--faces indices are the OBJ's quads (as Blender numbers its polygons), not the triangles
    they are read as; a selection of the quads within the radius picks what the radius picks."""
    rest, faces = flat_plane(2.0)
    count = int(round(np.sqrt(len(rest))))
    sculpt, _ = stamp(rest, faces, BUMP, [Dab((0.0, 0.0, 0.0), 1.0)])
    quad_plane_obj(tmp_path / "quads.obj", sculpt[:, [0, 2, 1]] * [1, 1, -1], count)  # Blender's OBJ axes
    mesh = read_mesh_file(tmp_path / "quads.obj")
    assert len(mesh.faces) == 2 * (count - 1) ** 2 and mesh.polygons.max() == (count - 1) ** 2 - 1
    assert (np.bincount(mesh.polygons) == 2).all()
    corners = rest.reshape(count, count, 3)
    centres = (corners[1:, :-1] + corners[1:, 1:] + corners[:-1, 1:] + corners[:-1, :-1]).reshape(-1, 3) / 4
    selected = np.flatnonzero(np.linalg.norm(centres, axis=1) < 0.95)
    np.savetxt(tmp_path / "faces.txt", selected, fmt="%d")
    chosen = vm.pick(str(tmp_path / "quads.obj"), at=(0, 0, 0), radius=1.0, faces=str(tmp_path / "faces.txt"),
                     resolution=RESOLUTION)
    whole = vm.pick(str(tmp_path / "quads.obj"), at=(0, 0, 0), radius=1.0, resolution=RESOLUTION)
    assert brush_distance(chosen.vdm, whole.vdm)["max"] < 1e-3
    assert brush_distance(chosen.vdm, BUMP)["max"] < 0.01
    np.save(tmp_path / "faces.npy", selected)
    again = vm.pick(str(tmp_path / "quads.obj"), at=(0, 0, 0), radius=1.0, faces=tmp_path / "faces.npy",
                    resolution=RESOLUTION)
    np.testing.assert_array_equal(again.vdm, chosen.vdm)


def test_a_view_orbited_anywhere_is_a_pair_of_screen_axes():
    """The top view given as its (right, up) pair is the top view; the right view's pair, named or
    given, turns the brush as the right view does (the auto view of a surface facing +Z is top)."""
    sculpt, faces, at = off_axis_sculpt()
    pair = vm.pick((sculpt, faces), at=at, radius=1.0, view=((1, 0, 0), (0, 1, 0)), resolution=RESOLUTION)
    np.testing.assert_array_equal(pair.vdm, off_axis_pick())
    assert pair.config.pick.view == "1.0,0.0,0.0,0.0,1.0,0.0" and pair.info["view"] == pair.config.pick.view
    named = vm.pick((sculpt, faces), at=at, radius=1.0, view="right", resolution=RESOLUTION)
    given = vm.pick((sculpt, faces), at=at, radius=1.0, view=np.array([[0, 1, 0], [0, 0, 1]]), resolution=RESOLUTION)
    np.testing.assert_array_equal(given.vdm, named.vdm)
    assert vm.pick((sculpt, faces), at=at, radius=1.0, resolution=RESOLUTION).info["view"] == "top"


def test_pick_config_repeats_the_brush_bit_for_bit_in_a_fresh_process(tmp_path, capsys):
    sculpt, faces, at = off_axis_sculpt()
    write_mesh(tmp_path / "sculpt.ply", sculpt, faces)
    out = tmp_path / "brushes" / "brush.exr"  # a folder not made yet
    code = main(["pick", str(tmp_path / "sculpt.ply"), "--at", *map(str, at), "--radius", "1", "--resolution", "32",
                 "--out", str(out)])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and len(lines) == 3, lines
    assert lines[0].startswith(f"{tmp_path / 'sculpt.ply'}: centre (1.372, 0, 3.757), normal (0.34")
    assert lines[0].endswith(", Y (0, 1, 0) in the file's axes (Z up, view top), 1 radius = 1 unit")
    assert lines[1].startswith("host at rest: estimated from the surface around the region, 0.1")
    assert "the map's worst stretch" in lines[1]
    assert lines[2].startswith(f"wrote {out}, {out.with_suffix('.toml')} and {out.with_suffix('.png')} (made the "
                               f"folder {out.parent}); distance of the baked brush to the region: mean "), lines[2]
    assert {p.name for p in out.parent.iterdir()} == {"brush.exr", "brush.toml", "brush.png", "brush.status.json"}
    status = json.loads((out.parent / "brush.status.json").read_text())  # what a client of the run folder reads
    assert status["state"] == "done" and status["message"].startswith("distance of the baked brush to the region")
    subprocess.run([sys.executable, "-m", "vdm_mitsuba.cli", "pick", "--config", str(out.with_suffix(".toml")),
                    "--out", str(tmp_path / "again.exr"), "--quiet"], check=True, capture_output=True)
    assert (tmp_path / "again.exr").read_bytes() == out.read_bytes()


def test_arrays_given_with_out_are_written_beside_it_so_its_toml_repeats_the_pick(tmp_path):
    rest, faces = host("sphere 4")
    at = on_host("sphere 4", 0.0)
    sculpt, _ = stamp(rest, faces, BUMP, [Dab(tuple(at), 1.0)])
    inside = np.flatnonzero(np.linalg.norm(rest[faces].mean(axis=1) - at, axis=1) < 0.9)
    brush = vm.pick((sculpt, faces), at=at, radius=1.0, base=(rest, faces), faces=inside, resolution=32,
                    out=tmp_path / "b.exr")
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"b.exr", "b.toml", "b.png", "b.status.json", "b.sculpt.ply", "b.base.ply", "b.faces.npy"}, names
    assert brush.config.pick.base == str(tmp_path / "b.base.ply")
    again = vm.pick(config=tmp_path / "b.toml", out=tmp_path / "c.exr")
    assert (tmp_path / "c.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    np.testing.assert_array_equal(again.vdm, brush.vdm)


# --- refusals: one line each, exit 2, nothing written ---

def refused(tmp_path, capsys, *arguments) -> str:
    before = set(tmp_path.iterdir())
    code = main(["pick", *map(str, arguments), "--out", str(tmp_path / "out.exr")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert set(tmp_path.iterdir()) == before
    return err.removeprefix("vdm-mitsuba pick: error: ")


def test_a_centre_farther_than_the_radius_from_the_surface_is_refused(tmp_path, capsys):
    rest, faces = flat_plane(2.0)
    write_mesh(tmp_path / "plane.ply", rest, faces)
    assert refused(tmp_path, capsys, tmp_path / "plane.ply", "--at", 0, 0, 1.5, "--radius", 1) == (
        "--at 0 0 1.5: the mesh's nearest vertex is 1.5 units away, farther than the radius 1; expected a point "
        "on or near the surface")


def test_a_region_reaching_the_meshs_border_is_refused_without_a_base(tmp_path, capsys):
    rest, faces = flat_plane(0.9)
    write_mesh(tmp_path / "small.ply", rest, faces)
    assert refused(tmp_path, capsys, tmp_path / "small.ply", "--at", 0, 0, 0, "--radius", 1) == (
        "--radius 1: the region around at 0 0 0 reaches the mesh's own border, which leaves no band of surface "
        "around it to estimate the host at rest from; pass --base REST (the mesh before the detail) or a smaller "
        "radius")
    assert vm.pick((rest, faces), at=(0, 0, 0), radius=1.0, base=(rest, faces), resolution=16).info["sag"] == 0
    # with the base nothing is estimated


def test_a_region_with_a_hole_is_refused(tmp_path, capsys):
    rest, faces = flat_plane(2.0)
    keep = np.linalg.norm(rest[faces].mean(axis=1) - [0.3, 0, 0], axis=1) > 0.1
    write_mesh(tmp_path / "holed.ply", rest, faces[keep])
    assert refused(tmp_path, capsys, tmp_path / "holed.ply", "--at", 0, 0, 0, "--radius", 1) == (
        "--radius 1: the region around at 0 0 0 has 2 boundary loops (a hole inside); expected a disk of surface "
        "(one piece, no hole, no handle)")


def test_a_region_with_a_handle_is_refused(tmp_path, capsys):
    """A torus with a cap cut out: one boundary loop, and a tunnel through it."""
    import pyvista as pv

    torus = pv.ParametricTorus(ringradius=1.0, crosssectionradius=0.4).triangulate().clean()
    vertices, faces = np.asarray(torus.points, np.float32), torus.faces.reshape(-1, 4)[:, 1:]
    write_mesh(tmp_path / "torus.ply", vertices, faces)
    assert refused(tmp_path, capsys, tmp_path / "torus.ply", "--at", 1.4, 0, 0, "--radius", 2.6, "--base",
                   tmp_path / "torus.ply") == (
        "--radius 2.6: the region around at 1.4 0 0 has 1 handle (a tunnel through it); expected a disk of surface "
        "(one piece, no hole, no handle)")


FOLD = ("--radius 1: the host folds over the brush plane within the region around at 0 0.2 0.6 (it curves away "
        "more than the view can see); expected a smaller radius or another view")


@pytest.mark.parametrize("with_base", [True, False])
def test_a_host_that_folds_over_the_brush_plane_is_refused(tmp_path, capsys, with_base):
    """A cylinder of radius 0.6: the ring at distance 1 lies past its sides."""
    rest, faces = shapes.cylinder(0.6, edge=0.05)
    write_mesh(tmp_path / "thin.ply", rest, faces)
    base = ["--base", tmp_path / "thin.ply"] if with_base else []
    assert refused(tmp_path, capsys, tmp_path / "thin.ply", "--at", 0, 0.2, 0.6, "--radius", 1, *base) == FOLD


@pytest.mark.parametrize("with_base", [True, False])
def test_a_radius_whose_ring_crosses_the_detail_is_said_with_the_radius_to_use(tmp_path, capsys, with_base):
    """The bump dabbed at radius 1 (its footprint 0.7 radii) on the sphere of radius 4, picked at
    0.4: the ring lies on the bump. The line names the smallest radius whose ring stays at rest,
    and that radius picks the bump."""
    import re

    rest, faces = host("sphere 4")
    at = on_host("sphere 4", 0.0)
    sculpt, _ = stamp(rest, faces, BUMP, [Dab(tuple(at), 1.0)])
    write_mesh(tmp_path / "bump.ply", sculpt, faces)
    write_mesh(tmp_path / "rest.ply", rest, faces)
    base = ["--base", tmp_path / "rest.ply"] if with_base else []
    line = refused(tmp_path, capsys, tmp_path / "bump.ply", "--at", *at, "--radius", 0.4, *base)
    how = ("the sculpt moved the base's vertices on it up to 1.7" if with_base
           else "the surface just outside it stands 0.")
    pattern = (r"--radius 0\.4: the ring at that radius crosses the detail around at 0 0 4 \(" + re.escape(how)
               + r"[^)]*\); expected --radius (0\.[67]\d*) or more, the smallest whose ring stays at rest")
    found = re.fullmatch(pattern, line)
    assert found, line
    enough = float(found.group(1))
    picked = vm.pick(str(tmp_path / "bump.ply"), at=at, radius=enough, resolution=RESOLUTION,
                     base=str(tmp_path / "rest.ply") if with_base else None)
    assert picked.info["distance"]["max"] < 0.02


def test_a_base_that_does_not_match_is_refused(tmp_path, capsys):
    rest, faces = flat_plane(2.0)
    write_mesh(tmp_path / "plane.ply", rest, faces)
    write_mesh(tmp_path / "other.ply", *flat_plane(1.5))
    other = len(flat_plane(1.5)[0]), len(flat_plane(1.5)[1])
    assert refused(tmp_path, capsys, tmp_path / "plane.ply", "--at", 0, 0, 0, "--radius", 1, "--base",
                   tmp_path / "other.ply") == (
        f"--base {tmp_path / 'other.ply'}: {other[0]} vertices and {other[1]} triangles, the sculpt {len(rest)} "
        f"and {len(faces)}; expected the mesh the sculpt was made from (the same vertices and faces: an earlier "
        "save, a lower multires level)")


def test_faces_that_name_no_faces_or_several_pieces_are_refused(tmp_path, capsys):
    rest, faces = flat_plane(2.0)
    write_mesh(tmp_path / "plane.ply", rest, faces)
    (tmp_path / "none.txt").write_text("")
    assert refused(tmp_path, capsys, tmp_path / "plane.ply", "--at", 0, 0, 0, "--radius", 1, "--faces",
                   tmp_path / "none.txt") == (
        f"--faces {tmp_path / 'none.txt'}: names no faces; expected the indices of the region's faces")
    centres = rest[faces].mean(axis=1)
    two = np.flatnonzero((np.linalg.norm(centres - [-0.6, 0, 0], axis=1) < 0.3)
                         | (np.linalg.norm(centres - [0.6, 0, 0], axis=1) < 0.3))
    np.savetxt(tmp_path / "two.txt", two, fmt="%d")
    assert refused(tmp_path, capsys, tmp_path / "plane.ply", "--at", 0, 0, 0, "--radius", 1, "--faces",
                   tmp_path / "two.txt") == (
        f"--faces {tmp_path / 'two.txt'}: the selection has 2 separate parts; expected a disk of surface "
        "(one piece, no hole, no handle)")
    (tmp_path / "past.txt").write_text(f"{len(faces)}\n")
    assert refused(tmp_path, capsys, tmp_path / "plane.ply", "--at", 0, 0, 0, "--radius", 1, "--faces",
                   tmp_path / "past.txt") == (
        f"--faces {tmp_path / 'past.txt'}: face {len(faces)} is not one of the mesh's {len(faces)} faces "
        "(counted from 0)")


@pytest.mark.parametrize("arguments, line", [
    (["--at", 0, 0, 0, "--radius", 0], "--radius 0.0: expected a positive radius in mesh units"),
    (["--at", 0, 0, 0, "--radius", 1, "--view", "side"],
     "--view 'side': expected auto, top, bottom, front, back, right, left or RX,RY,RZ,UX,UY,UZ (two square unit "
     "vectors)"),
    (["--at", 0, 0, 0, "--radius", 1, "--view", "1,0,0,1,0,0"],
     "--view '1,0,0,1,0,0': expected auto, top, bottom, front, back, right, left or RX,RY,RZ,UX,UY,UZ (two square "
     "unit vectors)"),
    (["--radius", 1], "--at None: expected a point X Y Z on or near the surface, mesh units"),
])
def test_bad_settings_are_refused_before_the_mesh_is_read(tmp_path, capsys, arguments, line):
    assert refused(tmp_path, capsys, tmp_path / "missing.ply", *arguments) == line


def test_a_remeshed_sculpt_is_told_from_the_dabs_tessellation_and_gives_the_dabbed_vdm():
    """scripts/bench_pick.py's ear (a lobe 0.85 radii high leaning 0.55 over) dabbed at the pole of an
    icosphere cap of radius 3 R (131,857 vertices), remeshed isotropically (PyMeshLab, edges 0.4 %
    of the cap's diagonal: every vertex new, spread evenly over the ear): the graph's map is true
    where the host is flat, so the remesh is told by how evenly the ear is tessellated over its own
    surface, the map pulled towards the host and the ear's lean undone (vdm_mitsuba.fitting.host);
    within the issue's bounds of the dabbed VDM at 512 px (0.0014 / 0.0087; trusted as the dab's own
    tessellation, 0.0042 / 0.017). Its edge stands 0.0035 radii off the host, so a ring at rest is
    just past it: picked at 1.05 R. Real Blender's remeshes: tests/integration/test_remesh_blender.py."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from make_scenes import ear

    resolution, radius = 512, 1.05
    truth = ear(resolution)
    rest, faces = shapes.sphere(3.0, 8, reach=2.6)
    rest = rest - np.float32([0, 0, 3])  # the pole at the origin
    sculpt, _ = stamp(rest, faces, truth, [Dab((0.0, 0.0, 0.0), 1.0)])
    remeshed = shapes.remeshed(sculpt, faces, percent=0.4)
    picked = vm.pick(remeshed, at=(0, 0, 0), radius=radius, resolution=resolution)
    found = brush_distance(picked.vdm, truth, radius)
    print(f"remeshed to {len(remeshed[0])} vertices: {found['mean']:.4f} / {found['max']:.4f} radii")
    assert found["mean"] < MEAN and found["max"] < MAX, found
