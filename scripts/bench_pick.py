"""How close and how fast ``pick`` gets a brush back off a curved sculpt (issue 25's figures).

    python scripts/bench_pick.py [--resolution 512] [--runs 3] [--skip-timing] [--json]

The host is SPEC section 7's: the top cap of an icosphere of radius 3 brush radii (pyvista's
subdivision 8, Blender's 9; the sphere's top at the origin, the cap down to z = -1.2: 131,857
vertices, Blender's has 126,476). On it the ear of scenes/ear.ply (scripts/make_scenes.py's
``ear``: a lobe 0.85 radii high leaning 0.55 over; the issue's third-party ear, GenVDM's, is not on
this machine) is dabbed with ``stamp`` (Blender's dab, SPEC section 7) at radius 1, top view: at
the pole, 20 degrees down the sphere, and at the pole re-tessellated, as artists leave a sculpt:
decimated (VTK's quadric decimation to half the triangles, as Blender's Decimate collapses them)
and remeshed (PyMeshLab's isotropic remeshing, edges 0.4 % of the cap's diagonal; picked at 1.05 radii, where
its ring is at rest, and compared at the dab's scale). Each is picked back with the
host estimated and, where the vertices are the rest's, with it known (--base). Rows:

- the symmetric surface distance (mean, max; brush radii) between the picked brush's displaced
  plane and the dabbed VDM's, at ``--resolution``, over their displaced regions (above 1e-3 radii);
- the round trip: the picked brush stamped on the host at rest, against the sculpt (symmetric
  surface distance over the vertices the dab moved);
- the flat sculpt: the ear dabbed on a grid plane whose vertices sit on the pixel centres, picked,
  against ``fit`` of the plane's middle 2 x 2 radii (its computed map) and against the VDM;
- the whole command, ``vdm-mitsuba pick CAP.ply --at ... --radius 1 --resolution R --out B.exr``
  on the 20-degree sculpt, as a user runs it: wall and CPU seconds of each run (start-up, reading,
  the pick, the EXR, TOML and preview written), the least of ``--runs``, and the machine's load.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_scenes import ear

import vdm_mitsuba as vm
from vdm_mitsuba.exchange.meshes import write_ply

# The scores need the grid mesh, the distance measure and Blender's dab, which the API's brushes
# reach only through files.
from vdm_mitsuba.fitting.targets import displaced_pixels
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import symmetric_surface_distance
from vdm_mitsuba.stamp import Dab, stamp
from vdm_mitsuba.vdm import at_radius

ROOT = Path(__file__).resolve().parent.parent
SPHERE, CAP = 3.0, 1.2  # brush radii: the sphere's radius, and how far down from its top the cap reaches
DOWN = np.radians(20.0)
REMESHED = 1.05  # brush radii: the remeshed sculpt is picked at this radius


def cap() -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float32, (F, 3) the icosphere's cap, its top at the origin."""
    import pyvista as pv

    sphere = pv.Icosphere(radius=SPHERE, nsub=8, center=(0, 0, -SPHERE))
    vertices, faces = np.asarray(sphere.points, np.float64), sphere.faces.reshape(-1, 4)[:, 1:]
    faces = faces[(vertices[faces, 2] >= -CAP).all(axis=1)]
    used = np.unique(faces)
    index = np.full(len(vertices), -1)
    index[used] = np.arange(len(used))
    return vertices[used].astype(np.float32), index[faces]


def decimated(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh with half its triangles, by VTK's quadric decimation (its border kept)."""
    import pyvista as pv

    mesh = pv.PolyData(vertices, np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64))
    fewer = mesh.decimate(0.5, boundary_constraints=True)
    return np.asarray(fewer.points, np.float32), fewer.faces.reshape(-1, 4)[:, 1:]


def remeshed(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh remeshed with even edges (PyMeshLab's isotropic explicit remeshing, 3 passes)."""
    import pymeshlab

    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int32)))
    meshes.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PercentageValue(0.4), iterations=3)
    mesh = meshes.current_mesh()
    return mesh.vertex_matrix().astype(np.float32), mesh.face_matrix()


def brush_distance(a: np.ndarray, b: np.ndarray, scale: float = 1.0) -> dict:
    """The symmetric surface distance of two brushes' displaced planes over their displaced regions,
    ``a`` picked at ``scale`` x ``b``'s radius."""
    b = at_radius(b, scale, len(a))  # b as a brush of a's radius holds it
    meshes = (scale * vdm_to_vertices(a), grid_faces(len(a))), (scale * vdm_to_vertices(b), grid_faces(len(b)))
    found = symmetric_surface_distance(*meshes, displaced_pixels(a), displaced_pixels(b))
    return {"mean": found["mean"], "max": found["max"]}


def round_trip(brush: np.ndarray, rest, faces, sculpt, at) -> dict:
    """The brush stamped where it was picked on the host at rest, against the sculpt."""
    back, _ = stamp(rest, faces, brush, [Dab(tuple(at), 1.0)])
    moved = np.linalg.norm(sculpt - rest, axis=1) > 1e-6
    found = symmetric_surface_distance((back, faces), (sculpt, faces), moved, moved)
    return {"mean": found["mean"], "max": found["max"]}


def flat_case(truth: np.ndarray, resolution: int) -> dict:
    """The ear dabbed on a flat grid plane (vertices on the pixel centres, 1.9 radii each way),
    picked; ``fit`` of the plane's middle 2 x 2 radii; both against the VDM and each other."""
    spacing = 2 / resolution
    steps = int(np.ceil((1.9 - spacing / 2) / spacing))
    c = spacing / 2 + spacing * np.arange(-steps - 1, steps + 1)
    y, x = np.meshgrid(c[::-1], c, indexing="ij")
    rest = np.stack([x, y, np.zeros_like(x)], axis=-1).reshape(-1, 3).astype(np.float32)
    faces = grid_faces(len(c))
    sculpt, _ = stamp(rest, faces, truth, [Dab((0.0, 0.0, 0.0), 1.0)])
    picked = vm.pick((sculpt, faces), at=(0, 0, 0), radius=1.0, resolution=resolution)
    middle = np.abs(rest[:, :2]).max(axis=1) < 1
    fitted = vm.fit((sculpt[middle], grid_faces(resolution)), resolution=resolution)
    return {"pick": brush_distance(picked.vdm, truth), "fit": brush_distance(fitted.vdm, truth),
            "pick_vs_fit": float(np.abs(picked.vdm - fitted.vdm).max())}


def time_command(sculpt: Path, at, resolution: int, out: Path, runs: int) -> dict:
    """Wall and CPU seconds of the whole ``vdm-mitsuba pick`` command, run by run."""
    command = [sys.executable, "-m", "vdm_mitsuba.cli", "pick", str(sculpt), "--at", *map(repr, map(float, at)),
               "--radius", "1", "--resolution", str(resolution), "--out", str(out), "--quiet"]
    walls, cpus = [], []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(command, check=True, cwd=ROOT)
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return {"wall": walls, "cpu": cpus, "best_wall": min(walls), "load": os.getloadavg()[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--runs", type=int, default=3, help="runs of the whole command (default 3)")
    parser.add_argument("--skip-timing", action="store_true")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()

    truth = ear(args.resolution)
    rest, faces = cap()
    down = np.array([SPHERE * np.sin(DOWN), 0.0, SPHERE * np.cos(DOWN) - SPHERE])
    figures = {"vertices": len(rest), "resolution": args.resolution, "cases": {}}
    with tempfile.TemporaryDirectory() as folder:
        for name, at in (("pole", np.zeros(3)), ("20 degrees down", down)):
            sculpt, _ = stamp(rest, faces, truth, [Dab(tuple(at), 1.0)])
            start = time.perf_counter()
            estimated = vm.pick((sculpt, faces), at=at, radius=1.0, resolution=args.resolution)
            seconds = time.perf_counter() - start
            known = vm.pick((sculpt, faces), at=at, radius=1.0, base=(rest, faces), resolution=args.resolution)
            figures["cases"][name] = {
                "estimated": brush_distance(estimated.vdm, truth), "known": brush_distance(known.vdm, truth),
                "round_trip": round_trip(estimated.vdm, rest, faces, sculpt, at), "seconds": seconds,
                "sag": estimated.info["sag"], "stretch": estimated.info["stretch"]}
            if name == "pole":
                # the ear's edge stands 0.0035 radii off the host, so a remesh's ring at rest is just past it
                for how, retessellate, radius in (("decimated", decimated, 1.0), ("remeshed", remeshed, REMESHED)):
                    mesh = retessellate(sculpt, faces)
                    again = vm.pick(mesh, at=at, radius=radius, resolution=args.resolution)
                    figures["cases"][f"pole, {how}"] = {"estimated": brush_distance(again.vdm, truth, radius),
                                                        "vertices": len(mesh[0])}
            else:
                write_ply(Path(folder) / "cap.ply", sculpt, faces)
        figures["flat"] = flat_case(truth, args.resolution)
        if not args.skip_timing:
            figures["command"] = time_command(Path(folder) / "cap.ply", down, args.resolution,
                                              Path(folder) / "brush.exr", args.runs)
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    print(f"ear on the cap of an icosphere of radius {SPHERE:g} radii ({figures['vertices']} vertices), "
          f"{args.resolution} px; symmetric surface distance to the dabbed VDM, mean / max radii")
    for name, case in figures["cases"].items():
        line = f"  {name:18s} estimated {case['estimated']['mean']:.4f} / {case['estimated']['max']:.4f}"
        if "known" in case:
            line += (f", host known {case['known']['mean']:.4f} / {case['known']['max']:.4f}, round trip "
                     f"{case['round_trip']['mean']:.4f} / {case['round_trip']['max']:.4f}; sag {case['sag']:.3f}, "
                     f"stretch {case['stretch']:.2f}x, pick {case['seconds']:.1f} s")
        else:
            line += f" ({case['vertices']} vertices)"
        print(line)
    flat = figures["flat"]
    print(f"  flat sculpt        pick {flat['pick']['mean']:.4f} / {flat['pick']['max']:.4f}, fit "
          f"{flat['fit']['mean']:.4f} / {flat['fit']['max']:.4f}; pick - fit at most {flat['pick_vs_fit']:.2g} radii")
    if "command" in figures:
        command = figures["command"]
        walls, cpus = (", ".join(f"{s:.1f}" for s in command[key]) for key in ("wall", "cpu"))
        print(f"  whole command, 20 degrees down: {command['best_wall']:.1f} s wall at best (runs: {walls} s wall, "
              f"{cpus} s CPU), load {command['load']:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
