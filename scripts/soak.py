"""Makes many brushes in one process through the API and follows its resident memory.

    python scripts/soak.py --model TINY [--brushes 200] [--resolution 32] [--iterations 3] [--out out/soak]

Each brush is a ``vm.generate`` of the tiny model (scripts/make_tiny_model.py) into its own run
folder (EXR, TOML, status; the hold taken and given back), with the guide loaded once, as a
long-lived process (the studio, a batch) makes them. Prints the resident set size every 20
brushes and its growth from brush 20 (once the caches are warm) to the last, and exits 1 when it
grew by more than ``--limit`` (10 %). Resident memory is read from /proc/self/statm (Linux).
"""
import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PROMPTS = ("a horn", "dragon scales", "a rivet", "a leaf", "an ear")


def resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, help="a tiny model folder (scripts/make_tiny_model.py)")
    parser.add_argument("--brushes", type=int, default=200)
    parser.add_argument("--resolution", type=int, default=32)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--limit", type=float, default=0.10, help="largest growth allowed from brush 20")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "soak")
    args = parser.parse_args(argv)
    import vdm_mitsuba as vm

    guide = vm.load_guide(args.model)
    start, marks = time.perf_counter(), {}
    for k in range(1, args.brushes + 1):
        vm.generate(PROMPTS[k % len(PROMPTS)], guide=guide, resolution=args.resolution, iterations=args.iterations,
                    views=1, render_res=2 * args.resolution, seed=k, out=args.out / f"brush_{k:03d}.exr",
                    snapshot_every=0)
        if k % 20 == 0 or k == args.brushes:
            marks[k] = resident_mb()
            print(f"brush {k:3d}: resident {marks[k]:.1f} MB ({time.perf_counter() - start:.0f} s)", flush=True)
    first = marks.get(20, next(iter(marks.values())))
    growth = marks[args.brushes] / first - 1
    print(f"resident memory after brush {args.brushes}: {marks[args.brushes]:.1f} MB, after brush 20: "
          f"{first:.1f} MB ({100 * growth:+.1f} %)")
    return 0 if growth <= args.limit else 1


if __name__ == "__main__":
    sys.exit(main())
