"""How well and how fast ``fit`` recovers the example targets at the default settings.

    python scripts/bench_fit.py [--resolution 128] [--targets scenes/leaning_bump.exr scenes/ear.ply] [--json]

For each target: the symmetric distance between the recovered surface and the target's over
their displaced regions (mean and max, brush radii) and the wall time of the whole job.
"""
import argparse
import json
import tempfile
import time
from pathlib import Path

import vdm_mitsuba as vm

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--targets", nargs="+", default=[str(SCENES / "leaning_bump.exr"), str(SCENES / "ear.ply")])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for target in args.targets:
            out = Path(folder) / (Path(target).stem + ".exr")
            start = time.perf_counter()
            distance = vm.fit(target, out=out, resolution=args.resolution).info["distance"]
            results[Path(target).name] = {"mean_distance": round(distance["mean"], 6),
                                          "max_distance": round(distance["max"], 6),
                                          "wall_s": round(time.perf_counter() - start, 1)}
    print(json.dumps({"resolution": args.resolution, "targets": results}) if args.json else
          "\n".join(f"{name}: {r}" for name, r in results.items()))


if __name__ == "__main__":
    main()
