"""Does ``pick`` refuse only what it cannot see? Picks at random centres and radii (issue 32's
"a pick that never refuses a region it can see").

    python scripts/sweep_pick.py [--picks 16] [--seed 2] [--resolution 64]

Real Blender (tests/integration/blender_hosts.py, the bpy of scripts/setup_blender.sh) dabs the
ear of scenes/ear.ply (scripts/make_scenes.py's ``ear``) at radius 1 on the top of a closed
icosphere of radius 3, and writes the sculpt as an artist leaves it: as dabbed, decimated to half
(Decimate, collapse), voxel-remeshed (Remesh, voxel 0.02) and dabbed with Dynamic Topology on
(constant detail 30). Each is picked with the host estimated at ``--picks`` centres within 40
degrees of the top and radii 0.3 to 1.2 (the same draws for each); a crossing's named radius is
picked in turn. Printed per sculpt: how many picked, how many were crossings whose named radius
then picked, crossings with no radius to name, and any other refusal, each in its own line (a
refusal at the named radius is the search's fault: it named a radius that does not pick).
"""
import argparse
import collections
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_scenes import ear

import vdm_mitsuba as vm
from vdm_mitsuba.assets.library import find_blender_python, write_brush_script
from vdm_mitsuba.exchange.images import write_exr

ROOT = Path(__file__).resolve().parent.parent
SPHERE = 3.0
STEMS = {"as dabbed": "ear", "decimated": "ear_decimated", "voxel-remeshed": "ear_voxel",
         "Dynamic Topology": "ear_dyntopo"}


def sculpts(folder: Path) -> dict:
    """The sculpts real Blender makes, by name: PLY paths in ``folder``."""
    write_exr(folder / "ear.exr", ear(256))
    write_brush_script(folder / "ear.exr", folder / "make_brush.py")
    top = [0.0, 0.0, SPHERE]
    spec = {"out": str(folder), "script": str(folder / "make_brush.py"),
            "hosts": {"sphere": {"kind": "sphere", "radius": SPHERE, "subdivisions": 7, "lowest": -4}},
            "sculpts": [{"name": "ear", "host": "sphere", "location": top, "radius": 1.0, "decimate": 0.5,
                         "voxel": 0.02},
                        {"name": "ear_dyntopo", "host": "sphere", "location": top, "radius": 1.0, "dyntopo": 30.0}]}
    (folder / "spec.json").write_text(json.dumps(spec))
    subprocess.run([find_blender_python(), str(ROOT / "tests" / "integration" / "blender_hosts.py"),
                    str(folder / "spec.json")], check=True, capture_output=True, timeout=600)
    return {name: folder / f"{stem}.ply" for name, stem in STEMS.items()}


def draws(count: int, seed: int) -> list:
    """``count`` (centre (3,), radius) on the sphere within 40 degrees of its top."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        down, around = np.radians(rng.uniform(0, 40)), rng.uniform(0, 2 * np.pi)
        centre = SPHERE * np.array([np.sin(down) * np.cos(around), np.sin(down) * np.sin(around), np.cos(down)])
        out.append((tuple(float(c) for c in centre), float(rng.uniform(0.3, 1.2))))
    return out


def sweep(mesh: Path, picks: list, resolution: int) -> collections.Counter:
    tally = collections.Counter()
    for at, radius in picks:
        for named in (False, True):
            try:
                vm.pick(mesh, at=at, radius=radius, resolution=resolution)
                tally["picked at the named radius" if named else "picked"] += 1
                break
            except vm.InputError as err:
                said = [h.value for h in err.hints if h.keyword == "radius"]  # only a crossing names one
                if said and not named:
                    radius = float(said[0])
                    continue
                kind = "crossing, no radius to name" if "crosses the detail" in str(err) and not named else "refused"
                tally[kind + (" at the named radius" if named else "")] += 1
                if kind == "refused" or named:
                    print(f"    at {' '.join(f'{c:.4g}' for c in at)} radius {radius:.4g}: {err}", flush=True)
                break
    return tally


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--picks", type=int, default=16)
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--resolution", type=int, default=64)
    args = parser.parse_args()
    picks = draws(args.picks, args.seed)
    with tempfile.TemporaryDirectory() as folder:
        for name, mesh in sculpts(Path(folder)).items():
            print(f"{name}:", flush=True)
            tally = sweep(mesh, picks, args.resolution)
            print("  " + ", ".join(f"{kind} {count}" for kind, count in sorted(tally.items())), flush=True)


if __name__ == "__main__":
    main()
