"""How long ``vdm-mitsuba fit`` takes as a whole command, and where its time goes.

    python scripts/bench_fit_command.py [--target scenes/ear.ply] [--resolution 512] [--runs 5]
                                        [--baseline DIR] [--json]

First the whole command, ``vdm-mitsuba fit TARGET --out OUT.exr --resolution R``, run RUNS
times, each in a fresh process as a user runs it (wall and CPU seconds: min, median, max); with
``--baseline DIR`` (a folder holding another version's ``vdm_mitsuba`` package, e.g. ``git
archive REV vdm_mitsuba | tar -x -C DIR``) that version's command too, the runs taking turns so
both see the same load, and whether the two wrote the same EXR bytes; then
the same fit once more inside this process, phase by phase: reading the target, its route (the
computed map or the mesh's UVs, and the bake), and the reporting checks the command prints (the
symmetric surface distance to the target, the self-intersecting faces), with PyMeshLab's count of
the same faces beside ours for comparison (its import included: the oracle of tests/test_metrics.py).
The machines here are shared: the 1-minute load average is printed before and after.
"""
import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# the phases use the stages fit runs one after the other, which the public API runs as one call
from vdm_mitsuba.config import resolve_config
from vdm_mitsuba.fitting.routes import choose_route
from vdm_mitsuba.fitting.targets import displaced_pixels, load_target
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.intersect import self_intersecting_faces
from vdm_mitsuba.meshes import symmetric_surface_distance

ROOT = Path(__file__).resolve().parents[1]


def whole_command(target: Path, resolution: int, runs: int, folder: Path, baseline: Path | None) -> dict:
    """Wall and CPU seconds of ``runs`` fresh ``vdm-mitsuba fit`` processes (min, median, max),
    of this checkout's package and, taking turns with it, of ``baseline``'s."""
    versions = {"this": Path(__file__).resolve().parents[1], **({"baseline": baseline} if baseline else {})}
    times = {name: {"wall": [], "cpu": []} for name in versions}
    printed = ""
    for _ in range(runs):
        for name, package in versions.items():
            command = [str(Path(sys.executable).parent / "vdm-mitsuba"), "fit", str(target), "--out",
                       str(folder / f"{name}.exr"), "--resolution", str(resolution)]
            env = dict(os.environ, PYTHONPATH=str(package))
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
            times[name]["wall"].append(time.perf_counter() - start)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            times[name]["cpu"].append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
            printed = printed or done.stdout.strip().splitlines()[-1]
    result = {"command": f"fit {target} --out OUT.exr --resolution {resolution}", "printed": printed}
    for name, kinds in times.items():
        result.update({f"{name}_{figure}_s": _spread(values) for figure, values in kinds.items()})
    if baseline:
        result["same_exr_bytes"] = (folder / "this.exr").read_bytes() == (folder / "baseline.exr").read_bytes()
    return result


def _spread(values: list) -> dict:
    return {"min": round(min(values), 2), "median": round(statistics.median(values), 2), "max": round(max(values), 2)}


def phases(target: Path, resolution: int) -> dict:
    """Seconds of each stage of one fit in this process, and the figures it reports."""
    clock, seconds = time.perf_counter(), {}

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = round(now - clock, 3)
        clock = now

    config = resolve_config("fit", str(target), None, None, resolution=resolution)
    mesh = load_target(config.fit.target, config.fit)
    lap("read the target")
    config, vdm, note, _ = choose_route(config, mesh)
    lap("route: " + note.split(" (")[0])
    vertices, faces = vdm_to_vertices(vdm), grid_faces(resolution)
    distance = symmetric_surface_distance((vertices, faces), (mesh.vertices, mesh.faces), displaced_pixels(vdm),
                                          mesh.displaced)
    lap("check: surface distance")
    ours = self_intersecting_faces(vertices, faces)
    lap("check: self-intersecting faces")
    import pymeshlab

    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(vertices.astype(np.float64), faces.astype(np.int32)))
    meshes.compute_selection_by_self_intersections_per_face()
    theirs = np.asarray(meshes.current_mesh().face_selection_array(), bool)
    lap("for comparison: the same faces by PyMeshLab, imported")
    return {"seconds": seconds, "distance": distance, "self_intersecting_faces": int(ours.sum()),
            "pymeshlab_agrees": bool(np.array_equal(ours, theirs)), "faces": len(faces)}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--target", type=Path, default=ROOT / "scenes" / "ear.ply")
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--baseline", type=Path, help="a folder holding another version's vdm_mitsuba package")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-fit-") as folder:
        result = {"load_before": round(load, 2),
                  **whole_command(args.target, args.resolution, args.runs, Path(folder), args.baseline),
                  **phases(args.target, args.resolution), "load_after": round(os.getloadavg()[0], 2)}
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"vdm-mitsuba {result['command']}  ({args.runs} fresh processes each; load {result['load_before']} "
          f"before, {result['load_after']} after, on {os.cpu_count()} cores)")
    for name in ("this", "baseline"):
        for figure in ("wall", "cpu"):
            spread = result.get(f"{name}_{figure}_s")
            if spread:
                print(f"  {name:>8} {figure:>4} s: median {spread['median']}, min {spread['min']}, max {spread['max']}")
    if "same_exr_bytes" in result:
        print(f"  the same EXR bytes: {result['same_exr_bytes']}")
    print(f"  it printed: {result['printed']}")
    print(f"one fit in this process, stage by stage ({result['faces']} grid faces):")
    for name, value in result["seconds"].items():
        print(f"  {value:7.3f} s  {name}")
    print(f"  self-intersecting faces {result['self_intersecting_faces']}, the same faces as PyMeshLab: "
          f"{result['pymeshlab_agrees']}")


if __name__ == "__main__":
    main()
