"""``pick`` on sculpts real Blender 5.0.1 remeshed: scripts/bench_pick.py's ear (scripts/make_scenes.py,
a lobe 0.85 radii high leaning 0.55 over) dabbed by Blender's VDM draw brush at the top of a
closed icosphere of radius 3 R (blender_hosts.py), then Sculpt Mode's Voxel Remesh (a Remesh
modifier, voxel size 0.02 R) and an isotropic remesh (PyMeshLab), every vertex new, spread
evenly over the sculpt; and dabbed with Dynamic Topology on (constant detail, 30 per R, about the
host's own edge), which splits and collapses the edges the stroke stretches and shrinks as it
sculpts. The truth is the VDM that was dabbed. Skipped without Blender, failed instead under
VDM_REQUIRE_BLENDER=1."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapes import remeshed
from test_blender import blender_python

import vdm_mitsuba as vm
from vdm_mitsuba.assets.library import write_brush_script
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.exchange.meshes import read_mesh_file
from vdm_mitsuba.fitting.targets import displaced_pixels
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import symmetric_surface_distance
from vdm_mitsuba.vdm import at_radius

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from make_scenes import ear

RESOLUTION = 256
TOP = (0.0, 0.0, 3.0)
# The ear's edge stands 0.0035 radii off the host, so a remesh's ring at rest is just past it (pick
# asks for 1.04 R); Dynamic Topology leaves the dab's edge where it was, and pick takes R itself.
RADIUS = {"voxel": 1.05, "isotropic": 1.05, "dyntopo": 1.0}
MEAN, MAX = 0.003, 0.02  # the bounds, radii (symmetric surface distance to the dabbed VDM)


@pytest.fixture(scope="module")
def sculpts(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("remeshed")
    write_exr(tmp / "ear.exr", ear(256))
    write_brush_script(tmp / "ear.exr", tmp / "make_brush.py")
    spec = {"out": str(tmp), "script": str(tmp / "make_brush.py"),
            "hosts": {"sphere": {"kind": "sphere", "radius": 3, "subdivisions": 7, "lowest": -4}},
            "sculpts": [{"name": "ear", "host": "sphere", "location": list(TOP), "radius": 1.0, "voxel": 0.02},
                        {"name": "ear_dyntopo", "host": "sphere", "location": list(TOP), "radius": 1.0,
                         "dyntopo": 30.0}]}
    (tmp / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run([blender_python(), str(Path(__file__).with_name("blender_hosts.py")), str(tmp / "spec.json")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return tmp


def distance(picked: np.ndarray, radius: float) -> dict:
    """Symmetric surface distance (radii of the dab) of a brush picked at ``radius`` to the dabbed VDM."""
    held = at_radius(ear(256), radius, RESOLUTION)  # the dabbed VDM as a brush of that radius holds it
    return symmetric_surface_distance((radius * vdm_to_vertices(picked), grid_faces(RESOLUTION)),
                                      (radius * vdm_to_vertices(held), grid_faces(RESOLUTION)),
                                      displaced_pixels(picked), displaced_pixels(held))


@pytest.mark.parametrize("how", ["voxel", "isotropic", "dyntopo"])
def test_a_remeshed_sculpt_gives_the_dabbed_vdm(sculpts, how):
    if how == "isotropic":
        sculpt = read_mesh_file(sculpts / "ear.ply")
        mesh = remeshed(sculpt.vertices, sculpt.faces, edge=0.03)
    else:
        mesh = sculpts / f"ear_{how}.ply"
    picked = vm.pick(mesh, at=TOP, radius=RADIUS[how], resolution=RESOLUTION)
    found = distance(picked.vdm, RADIUS[how])
    print(f"{how}: {found['mean']:.4f} / {found['max']:.4f} radii from the dabbed VDM, the map's worst "
          f"stretch {picked.info['stretch']:.2f}x")
    assert found["mean"] < MEAN and found["max"] < MAX
