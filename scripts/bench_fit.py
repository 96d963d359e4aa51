"""How well and how fast ``fit`` recovers the example targets, route by route.

    python scripts/bench_fit.py [--resolutions 128 512] [--routes ...] [--targets ...] [--iterations N] [--json]

Targets: the shipped scenes/leaning_bump.exr, scenes/ear.ply (no UVs), scenes/hook.ply and
scenes/cave.ply (with UVs), and, written afresh into a temporary folder (scripts/make_scenes.py),
targets without UVs harder than the ear: ``hook_no_uvs.ply`` (hook.ply without its UVs),
``claw.ply`` (deeper, thinner and leaning further than the hook, on a 257 x 257 grid as a
sculpted Blender Grid) and ``claw_remeshed.ply``, ``hook_remeshed.ply`` (the same shapes on
irregular triangulations of about 60,000 vertices spread evenly over the surface, as a remeshed
sculpt has). Routes:

- ``bake``: ``--method bake``, the mesh's own UVs;
- ``parameterise``: the whole command ``vdm-mitsuba fit TARGET --method parameterise`` as a user
  runs it (a subprocess: its wall time includes starting Python), the computed map fit uses
  (vdm_mitsuba.fitting.mapping: uniform harmonic over the polygons' sides);
- ``cotangent``, ``slim``: the alternatives measured against it, baked the same way: libigl's
  cotangent harmonic map, and SLIM_ITERATIONS of SLIM (symmetric Dirichlet, boundary held) from
  fit's map; their wall time is the map and the bake only (a map made once per target);
- ``optimise``: ``--method optimise`` at fit's current defaults (what fit did before with a
  mesh without usable UVs); ``previous``: the same at the defaults before the coarse-to-fine
  schedule (``PREVIOUS_DEFAULTS``; half an hour or more per target at 512 px: not run unless asked).

Each row: the symmetric surface distance (mean, max, brush radii) between the result's grid mesh
and that of the VDM the target was made from, at the same resolution, over the clearly displaced
region (target displacement above 0.02 radii); the distance ``fit`` prints (to the target mesh
itself, over its displaced region: ``mesh_mean``, ``mesh_max``); the result's self-intersecting
faces (vdm_mitsuba.metrics, the paper's measure), in %; a bake's worst stretch; the wall time;
the machine's 1-minute load average. A route the target does not allow is reported with the reason.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_scenes import SHAPES, claw, ear, hook, remeshed_mesh, shape_mesh, shape_vdm

import vdm_mitsuba as vm
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.exchange.meshes import read_mesh, write_ply

# The scores below need the grid mesh, the distance measure, the target as fit reads it and the
# maps fit does not use, which the public API does not expose.
from vdm_mitsuba.fitting.bake import bake
from vdm_mitsuba.fitting.mapping import worst_stretch
from vdm_mitsuba.fitting.routes import computed_map
from vdm_mitsuba.fitting.targets import load_target
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import symmetric_surface_distance
from vdm_mitsuba.metrics import self_intersection_ratio
from vdm_mitsuba.vdm import resample, zero_border

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
# fit's optimisation defaults before the coarse-to-fine schedule (docs/fit.md): one level of 1000
# iterations, every grid vertex and target point in the surface term, cameras 10 to 60 degrees up.
PREVIOUS_DEFAULTS = {"iterations": 1000, "coarse_res": 0, "surface_samples": 0, "elevation_min": 10.0}
CLEARLY_DISPLACED = 0.02  # radii
SLIM_ITERATIONS = 3  # the issue's: three from the harmonic map took its ear's max at 128 px lowest
ROUTES = ["bake", "parameterise", "cotangent", "slim", "optimise", "previous"]


def shipped(name):
    return lambda folder: SCENES / name


def written(name, mesh):
    def write(folder):
        if not (folder / name).exists():
            write_ply(folder / name, *mesh())
        return folder / name
    return write


# Each target: what writes it (into the folder given) and the VDM it was made from, at a resolution.
TARGETS = {"leaning_bump.exr": (shipped("leaning_bump.exr"),
                                lambda r: resample(read_exr(SCENES / "leaning_bump.exr"), r)),
           "ear.ply": (shipped("ear.ply"), lambda r: resample(ear(256), r)),
           **{f"{name}.ply": (shipped(f"{name}.ply"), lambda r, s=shape: shape_vdm(s, r))
              for name, shape in SHAPES.items()},
           "hook_no_uvs.ply": (written("hook_no_uvs.ply", lambda: read_mesh(SCENES / "hook.ply")),
                               lambda r: shape_vdm(hook, r)),
           "claw.ply": (written("claw.ply", lambda: shape_mesh(claw, 257)[:2]), lambda r: shape_vdm(claw, r)),
           "claw_remeshed.ply": (written("claw_remeshed.ply", lambda: remeshed_mesh(claw, 60000)),
                                 lambda r: shape_vdm(claw, r)),
           "hook_remeshed.ply": (written("hook_remeshed.ply", lambda: remeshed_mesh(hook, 60000)),
                                 lambda r: shape_vdm(hook, r))}


def score(vdm: np.ndarray, reference: np.ndarray, target) -> dict:
    """Distance to ``reference`` over its clearly displaced pixels and to the target mesh as fit
    measures it, and self-intersection."""
    faces = grid_faces(len(vdm))
    region = np.linalg.norm(reference, axis=-1).ravel() > CLEARLY_DISPLACED
    vertices = vdm_to_vertices(vdm)
    d = symmetric_surface_distance((vertices, faces), (vdm_to_vertices(reference), faces), region, region)
    moved = np.linalg.norm(vdm, axis=-1).ravel() > 1e-3
    m = symmetric_surface_distance((vertices, faces), (target.vertices, target.faces), moved, target.displaced)
    return {"mean_distance": round(d["mean"], 6), "max_distance": round(d["max"], 6),
            "mesh_mean": round(m["mean"], 6), "mesh_max": round(m["max"], 6),
            "self_intersection_pct": round(100 * self_intersection_ratio(vertices, faces), 3)}


MAPS = {}  # (target, route) -> the map and the seconds it took, made once for all resolutions


def other_map(path: Path, target, route: str):
    """The cotangent harmonic map, or SLIM from fit's map: (vertices, faces, uvs) of the welded mesh,
    and the seconds it took."""
    if (path, route) not in MAPS:
        start = time.perf_counter()
        MAPS[path, route] = make_map(target, route), time.perf_counter() - start
    return MAPS[path, route]


def make_map(target, route: str):
    import igl

    vertices, faces, uvs = computed_map(target)
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    loop = igl.boundary_loop(f)
    rest = 2 * uvs[loop] - 1
    if route == "cotangent":
        xy = igl.harmonic(v, f, loop, rest, 1)
    else:
        data = igl.slim_precompute(np.asfortranarray(v), np.asfortranarray(f.astype(np.int32)),
                                   np.asfortranarray(2 * uvs - 1), igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                                   loop.astype(np.int32), np.asfortranarray(rest), 1e5)
        xy = np.array(igl.slim_solve(data, SLIM_ITERATIONS))
        xy[loop] = rest  # held softly by SLIM: put back where they rest
    flipped = len(igl.flipped_triangles(xy, f))
    if flipped:
        raise vm.InputError(f"{route}: the map flips {flipped} triangles")
    return vertices, faces, (xy + 1) / 2


def run(path: Path, reference, resolution: int, route: str, iterations: int | None, folder: Path) -> dict:
    out = folder / f"{path.stem}_{resolution}_{route}.exr"
    try:
        target = load_target(path)
        start, stretch = time.perf_counter(), None
        if route == "parameterise":
            command = [str(Path(sys.executable).parent / "vdm-mitsuba"), "fit", str(path), "--out", str(out),
                       "--resolution", str(resolution), "--method", "parameterise", "--quiet"]
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode:
                raise vm.InputError(done.stderr.strip())
            vdm, stretch = read_exr(out), float(done.stdout.split("worst stretch ")[1].split("x")[0])
        elif route in ("cotangent", "slim"):
            (vertices, faces, uvs), seconds = other_map(path, target, route)
            start -= seconds  # the map's time counts at each resolution
            vdm = zero_border(bake(vertices, faces, uvs, resolution, cover=False))
            stretch = worst_stretch(vertices, faces, uvs)
        else:
            options = {"bake": {"method": "bake"}, "optimise": {"method": "optimise"},
                       "previous": {"method": "optimise", **PREVIOUS_DEFAULTS}}[route]
            if iterations and route != "bake":
                options["iterations"] = iterations
            brush = vm.fit(path, out=out, resolution=resolution, **options)
            vdm, stretch = brush.vdm, brush.info["stretch"]
    except vm.InputError as err:
        return {"skipped": str(err)}
    wall = time.perf_counter() - start
    return {**score(vdm, reference(resolution), target), "stretch": stretch and round(stretch, 2),
            "wall_s": round(wall, 1)}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resolutions", type=int, nargs="+", default=[128, 512])
    parser.add_argument("--routes", nargs="+", choices=ROUTES, default=ROUTES[:-1])
    parser.add_argument("--iterations", type=int, help="optimisation steps (default: fit's own)")
    parser.add_argument("--targets", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as folder:
        for name in args.targets:
            write, reference = TARGETS[name]
            path = write(Path(folder))
            for resolution in args.resolutions:
                for route in args.routes:
                    row = run(path, reference, resolution, route, args.iterations, Path(folder))
                    results.append({"target": name, "resolution": resolution, "route": route, **row,
                                    "load_average": round(os.getloadavg()[0], 1)})
                    if not args.json:
                        print(json.dumps(results[-1]), flush=True)
    if args.json:
        print(json.dumps({"iterations": args.iterations or "fit's default", "results": results}))


if __name__ == "__main__":
    main()
