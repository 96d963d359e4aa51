"""``pick`` on hosts that real Blender 5.0.1 made, sculpted and exported (blender_hosts.py, one
Blender process for the module): an icosphere cap of radius 3 and an open tube of radius 2 (in
brush radii), each dabbed once by Blender's VDM draw brush with a known, asymmetric VDM that
overhangs, at the top and off-axis, in top view; the same sculpts re-tessellated by a Decimate
modifier; written by Blender's exporters with their defaults (PLY Z up, OBJ Y up). In every
case the truth is the VDM that was dabbed. Skipped without Blender, failed instead under
VDM_REQUIRE_BLENDER=1.
"""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from shapes import leaning_bump, remeshed
from test_blender import blender_python

from vdm_mitsuba.assets.library import write_brush_script
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import symmetric_surface_distance
from vdm_mitsuba.stamp import Dab, stamp
from vdm_mitsuba.vdm import pixel_positions, sample

RESOLUTION = 128  # of the picked brushes
CLEARLY_DISPLACED = 1e-3  # radii: the truth's pixels whose distance is measured
# the hosts: the cap of an icosphere of radius 3 down to z = 0.5, 17,286 vertices (edges 0.06
# radii); an open tube of radius 2 along Y, 192 x 122 vertices (edges 0.065 x 0.066)
HOSTS = {"sphere": {"kind": "sphere", "radius": 3, "subdivisions": 7, "lowest": 0.5},
         "cylinder": {"kind": "cylinder", "radius": 2, "segments": 192, "length": 8, "rings": 120}}
# Without the base, the bounds (symmetric surface distance to the dabbed VDM, radii; set
# for 126k vertices on the cap) hold at these hosts' density: measured 0.0011-0.0017 mean,
# 0.0061-0.0089 max (the exact inverse, the density's floor: 0.0005-0.0013, 0.0028-0.0089).
MEAN, MAX = 0.003, 0.02
# Re-tessellated at half the vertices, the bounds too: measured 0.0012 / 0.0077 on the cap
# and 0.0028 / 0.0112 on the tube, whose decimated surface is the sculpt's to 1.5e-7, so its error
# is the map's (vdm_mitsuba.fitting.host: without the pull and the even normal, 0.0033 / 0.025).
DECIMATED_MEAN, DECIMATED_MAX = MEAN, MAX
DOWN = np.radians(20)  # the off-axis dab on the sphere: 20 degrees from the pole
AROUND = 0.6  # and on the tube: 34 degrees around it from the top
SCULPTS = {
    "sphere_pole": ("sphere", (0.0, 0.0, 3.0), 0.5),
    "sphere_off": ("sphere", tuple(3 * np.array([np.sin(DOWN) * np.cos(0.5), np.sin(DOWN) * np.sin(0.5),
                                                 np.cos(DOWN)])), None),
    "cylinder_top": ("cylinder", (0.0, 0.3, 2.0), 0.5),
    "cylinder_off": ("cylinder", (2 * np.sin(AROUND), -0.2, 2 * np.cos(AROUND)), None),
}


def dabbed_vdm() -> np.ndarray:
    """(256, 256, 3) the VDM Blender dabs: a bump 0.5 radii high leaning 0.6 towards +X (its far
    side overhangs) and sheared along Y by 0.2 x (so a mirror in either axis shows)."""
    return leaning_bump(256, lean=0.6, twist=0.2, height=0.5)


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    python = blender_python()
    tmp = tmp_path_factory.mktemp("hosts")
    write_exr(tmp / "dabbed.exr", dabbed_vdm())
    write_brush_script(tmp / "dabbed.exr", tmp / "make_brush.py")
    spec = {"out": str(tmp), "script": str(tmp / "make_brush.py"), "hosts": HOSTS,
            "sculpts": [{"name": name, "host": host, "location": list(location), "radius": 1.0, "decimate": ratio}
                        for name, (host, location, ratio) in SCULPTS.items()]}
    (tmp / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run([python, str(Path(__file__).with_name("blender_hosts.py")), str(tmp / "spec.json")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return {"tmp": tmp, "report": json.loads(done.stdout.strip().splitlines()[-1])}


def truth(resolution: int = RESOLUTION) -> np.ndarray:
    """The dabbed VDM at the pixel centres of a brush of ``resolution``, as Blender sampled it."""
    return sample(dabbed_vdm(), pixel_positions(resolution))


def distance(vdm: np.ndarray, reference: np.ndarray) -> dict:
    """Symmetric surface distance (radii) of the displaced planes over the reference's clearly displaced pixels."""
    faces = grid_faces(len(reference))
    region = np.linalg.norm(reference, axis=-1).ravel() > CLEARLY_DISPLACED
    return symmetric_surface_distance((vdm_to_vertices(vdm), faces), (vdm_to_vertices(reference), faces),
                                      region, region)


def rest_and_sculpt(hosts, name: str) -> tuple:
    """(V, 3) rest vertices, (F, 3) triangles and (V, 3) sculpted vertices in Blender's order and axes."""
    host = SCULPTS[name][0]
    tmp = hosts["tmp"]
    return (np.load(tmp / f"{host}_rest.npy"), np.load(tmp / f"{host}_faces.npy"),
            np.load(tmp / f"{name}_sculpted.npy"))


def exact_inverse(hosts, name: str, resolution: int = RESOLUTION) -> np.ndarray:
    """The floor of a bake with the host known (SPEC section 7): at the projection of each rest
    vertex B onto the brush plane, (S - B).(X, Y, n) / r for its sculpted S, linear between the
    projections (their Delaunay triangulation), zero outside."""
    from scipy.interpolate import LinearNDInterpolator

    rest, faces, sculpted = rest_and_sculpt(hosts, name)
    location = np.array(SCULPTS[name][1])
    _, (frame,) = stamp(rest, faces, dabbed_vdm(), [Dab(tuple(location), 1.0)])
    near = np.linalg.norm(rest - location, axis=1) < 1.3  # the ring at rest and a little beyond
    offsets = (rest[near] - location).astype(np.float64)
    values = (sculpted[near] - rest[near]).astype(np.float64) @ frame.T
    return LinearNDInterpolator(offsets @ frame[:2].T, values, fill_value=0)(pixel_positions(resolution))


def test_blender_dabbed_what_stamp_dabs(hosts):
    """The truth is the dabbed VDM: Blender's dab on each host equals stamp's (SPEC section 7)."""
    for name, (_, location, _) in SCULPTS.items():
        rest, faces, sculpted = rest_and_sculpt(hosts, name)
        ours, _ = stamp(rest, faces, dabbed_vdm(), [Dab(location, 1.0)])
        moved = (np.abs(sculpted - rest).max(axis=1) > 0).sum()
        print(f"{name}: {moved} vertices moved, Blender vs stamp {np.abs(ours - sculpted).max():.1e} radii")
        assert moved > 300 and np.abs(ours - sculpted).max() < 1e-5, name


def file_point(point, suffix: str) -> tuple:
    """A point of Blender's world as a file of ``suffix`` writes it: the OBJ exporter's (x, z, -y), Y up."""
    x, y, z = point
    return (x, z, -y) if suffix == ".obj" else (x, y, z)


def pick(hosts, name: str, suffix: str = ".ply", base: bool = False, stem: str | None = None, **options):
    """vm.pick of sculpt ``name`` (file NAME or STEM + suffix) at its dab, radius 1, auto view."""
    import vdm_mitsuba as vm

    tmp, host = hosts["tmp"], SCULPTS[name][0]
    return vm.pick(tmp / f"{stem or name}{suffix}", at=file_point(SCULPTS[name][1], suffix), radius=1.0,
                   base=tmp / f"{host}_rest{suffix}" if base else None, resolution=RESOLUTION, **options)


def round_trip(hosts, name: str, vdm: np.ndarray) -> dict:
    """``vdm`` stamped where the sculpt's dab was, on its host at rest, against Blender's sculpt:
    the symmetric surface distance (radii) over the vertices either moved."""
    rest, faces, sculpted = rest_and_sculpt(hosts, name)
    again, _ = stamp(rest, faces, vdm, [Dab(SCULPTS[name][1], 1.0)])
    moved = [np.abs(mesh - rest).max(axis=1) > 0 for mesh in (again, sculpted)]
    return symmetric_surface_distance((again, faces), (sculpted, faces), *moved)


def figures(d: dict) -> str:
    return f"mean {d['mean']:.4f}, max {d['max']:.4f} radii"


# The tube is made of quads, which VTK's reader splits along the diagonal their shape suggests: its
# dabbed quads are split otherwise than its rest's (396 of 46,464 triangles), and pick takes the
# base's split (it checks polygons, not triangles).
@pytest.mark.parametrize("name", SCULPTS)
def test_with_the_base_the_brush_is_the_dabbed_vdm_to_the_bakes_floor(hosts, name):
    picked = pick(hosts, name, base=True)
    ours, floor = distance(picked.vdm, truth()), distance(exact_inverse(hosts, name), truth())
    print(f"{name} with the base: {figures(ours)} from the dabbed VDM; the exact inverse {figures(floor)}")
    assert picked.info["host"] == "base" and picked.info["view"] == "top"
    # The floor interpolates between the rest vertices' projections (their Delaunay triangles); a bake
    # interpolates over the mesh's own, and the tube's quads are split by their own diagonals: 0.0081
    # against the floor's 0.0077 at the top, the same mean.
    worst = 1.1 if SCULPTS[name][0] == "cylinder" else 1.02
    assert ours["mean"] <= 1.02 * floor["mean"] and ours["max"] <= worst * floor["max"]


@pytest.mark.parametrize("name", SCULPTS)
def test_without_the_base_the_brush_is_the_dabbed_vdm_and_stamps_back_the_sculpt(hosts, name):
    picked = pick(hosts, name)
    ours, back = distance(picked.vdm, truth()), round_trip(hosts, name, picked.vdm)
    print(f"{name}, host estimated: {figures(ours)} from the dabbed VDM; stamped back, {figures(back)} from the "
          f"sculpt; {picked.info['frame']}")
    assert picked.info["host"] == "estimated" and picked.info["view"] == "top"  # auto: top looks straight at it
    assert ours["mean"] < MEAN and ours["max"] < MAX
    assert back["mean"] < 0.002 and back["max"] < 0.02  # the issue's


@pytest.mark.parametrize("name", [name for name, (_, _, ratio) in SCULPTS.items() if ratio])
def test_a_re_tessellated_sculpt_gives_the_dabbed_vdm(hosts, name):
    picked = pick(hosts, name, stem=f"{name}_decimated")
    ours = distance(picked.vdm, truth())
    print(f"{name} decimated to {hosts['report']['files'][f'{name}_decimated.ply']['vertices']} vertices, host "
          f"estimated: {figures(ours)} from the dabbed VDM")
    assert ours["mean"] < DECIMATED_MEAN and ours["max"] < DECIMATED_MAX


@pytest.mark.parametrize("name", [name for name, (_, _, ratio) in SCULPTS.items() if ratio])
def test_a_remeshed_sculpt_stamps_back_the_sculpt(hosts, name):
    """Remeshed isotropically (edges 0.03 units, every vertex new): the brush is not the dabbed VDM
    within the bounds (0.0057 / 0.019 on the cap, 0.0085 / 0.030 on the tube: the bump's twist is
    not a lean, and a remesh leaves a surface that many brushes stamp, with no trace of which one
    was dabbed), but stamped back where it was picked it gives Blender's sculpt within the issue's
    bounds for a re-tessellated sculpt (mean 0.003, max 0.03): 0.0008 / 0.013 and 0.0012 / 0.016."""
    import vdm_mitsuba as vm

    _, faces, sculpted = rest_and_sculpt(hosts, name)
    picked = vm.pick(remeshed(sculpted, faces, edge=0.03), at=SCULPTS[name][1], radius=1.0, resolution=RESOLUTION)
    back = round_trip(hosts, name, picked.vdm)
    print(f"{name} remeshed: stamped back, {figures(back)} from the sculpt; {figures(distance(picked.vdm, truth()))} "
          "from the dabbed VDM")
    assert back["mean"] < 0.003 and back["max"] < 0.03


@pytest.mark.parametrize("base", [True, False])
def test_blenders_y_up_obj_gives_the_brush_of_its_z_up_ply(hosts, base):
    """The OBJ exporter's defaults: Y up, the vertices split at every UV seam and normal; `at` in
    the file's axes, the views as Blender's (up axis auto: Y for OBJ)."""
    from_obj, from_ply = (pick(hosts, "sphere_off", suffix, base=base) for suffix in (".obj", ".ply"))
    assert from_obj.info["view"] == "top"
    # the OBJ keeps 6 decimals of each coordinate
    np.testing.assert_allclose(from_obj.vdm, from_ply.vdm, rtol=0, atol=1e-5)
