"""How well and how fast ``harvest`` finds and picks every detail of a sculpt (issue 32's figures).

    python scripts/bench_harvest.py [--resolution 512] [--skip-command] [--json]

The host is scripts/bench_pick.py's: the top cap of an icosphere of radius 3 brush radii (131,857
vertices, SPEC section 7). On it four VDMs are dabbed with ``stamp`` (Blender's dab) in top view:
the ear of scenes/ear.ply at the top (radius 0.8), a leaning bump and a Gaussian lobe 38 degrees
down two sides (radii 0.45 and 0.4) and an L on a third (0.4): no detail within another's band
(1.7 radii), each band on the cap. Harvested with the base and with
the host estimated, at ``--resolution``. Rows, per brush found:

- the dab it matches and the distance of its centre from the dab's (radii);
- the round trip: the brush stamped where it was found (its centre, radius and view) on the host
  at rest, against the sculpt (symmetric surface distance over the vertices within its radius,
  mean / max, radii of the brush);

and the time of ``vm.harvest`` (in process), and of the whole command, ``vdm-mitsuba harvest
CAP.ply [--base REST.ply] --resolution R --out DIR`` as a user runs it (start-up, reading, every
pick, every EXR, TOML and preview, the contact sheet, the index and the Blender library), with the
machine's load.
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
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from bench_pick import SPHERE, cap
from make_scenes import ear
from shapes import gaussian_lobe, l_shape, leaning_bump

import vdm_mitsuba as vm
from vdm_mitsuba.exchange.meshes import write_ply

# The sculpt needs Blender's dab; the round trip is harvest's own measure (its index's).
from vdm_mitsuba.fitting.harvest import stamped_back
from vdm_mitsuba.stamp import Dab, stamp

ROOT = Path(__file__).resolve().parent.parent
DOWN = np.radians(38.0)


def dabs(resolution: int = 256) -> list:
    """(name, VDM, centre on the cap, radius): four details, none within another's band."""
    def down(turn: float) -> tuple:
        return (SPHERE * np.sin(DOWN) * np.cos(turn), SPHERE * np.sin(DOWN) * np.sin(turn),
                SPHERE * np.cos(DOWN) - SPHERE)

    return [("ear", ear(resolution), (0.0, 0.0, 0.0), 0.8),
            ("bump", leaning_bump(resolution, lean=0.5, height=0.5), down(0.0), 0.45),
            ("lobe", gaussian_lobe(resolution, width=0.3, lean=0.3, height=0.6), down(2.1), 0.4),
            ("ell", l_shape(resolution), down(4.2), 0.4)]


def command_seconds(sculpt: Path, base: Path | None, resolution: int, out: Path) -> float:
    command = [sys.executable, "-m", "vdm_mitsuba.cli", "harvest", str(sculpt), "--resolution", str(resolution),
               "--out", str(out)] + (["--base", str(base)] if base else [])
    start = time.perf_counter()
    subprocess.run(command, check=True, cwd=ROOT, capture_output=True)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--skip-command", action="store_true", help="leave out the whole command's timing")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()

    rest, faces = cap()
    sculpt = rest
    details = dabs()
    for _, vdm, at, radius in details:
        sculpt, _ = stamp(sculpt, faces, vdm, [Dab(at, radius)])
    figures = {"vertices": len(rest), "resolution": args.resolution, "load": os.getloadavg()[0], "runs": {}}
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_ply(folder / "cap.ply", sculpt, faces)
        write_ply(folder / "rest.ply", rest, faces)
        for how, base in (("with the base", folder / "rest.ply"), ("estimated", None)):
            start = time.perf_counter()
            harvested = vm.harvest(folder / "cap.ply", base=base, resolution=args.resolution)
            seconds = time.perf_counter() - start
            rows = []
            for h in harvested:
                nearest = min(details, key=lambda d: np.linalg.norm(np.subtract(h.detail.at, d[2])))
                rows.append({"name": h.detail.name, "dab": nearest[0], "radius": h.detail.radius,
                             "off": float(np.linalg.norm(np.subtract(h.detail.at, nearest[2]))) / nearest[3],
                             "round_trip": stamped_back(rest, faces, sculpt, h)})  # on the true host, estimated or not
            run = {"seconds": seconds, "brushes": rows}
            if not args.skip_command:
                run["command"] = command_seconds(folder / "cap.ply", base, args.resolution, folder / how.split()[0])
            figures["runs"][how] = run
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    print(f"four details on the cap of an icosphere of radius {SPHERE:g} ({figures['vertices']} vertices), "
          f"{args.resolution} px, load {figures['load']:.1f} on {os.cpu_count()} cores")
    for how, run in figures["runs"].items():
        command = f", the whole command {run['command']:.1f} s" if "command" in run else ""
        print(f"  {how}: {len(run['brushes'])} brushes, vm.harvest {run['seconds']:.1f} s{command}")
        for row in run["brushes"]:
            trip = row["round_trip"]
            print(f"    {row['name']} ({row['dab']}): radius {row['radius']:.3f}, centre {row['off']:.3f} radii "
                  f"off the dab's; stamped back {trip['mean']:.4f} / {trip['max']:.4f} radii")
    return 0


if __name__ == "__main__":
    sys.exit(main())
