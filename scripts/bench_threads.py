"""Does torch's thread count shape a CPU brush, and does ``generate --config`` of its TOML remake it?

    python scripts/bench_threads.py [--iterations 30] [--threads 1 2] [--model DIR]

For each thread count N: ``vdm-mitsuba generate`` in its own process under OMP_NUM_THREADS=N
(as a Ray task runs with one), then ``generate --config`` of the TOML it wrote in a plain shell
(torch's default thread count here). Printed: the largest difference between the brushes of
two thread counts (brush radii), and between each brush and its remake from the TOML (0: bit for
bit; the TOML's [result] threads is what makes it so). Without --model a tiny random model is
made (scripts/make_tiny_model.py).
"""
import argparse
import os
import subprocess
import sys
import tempfile
from itertools import combinations
from pathlib import Path

import numpy as np

from vdm_mitsuba.exchange.images import read_exr

REPO = Path(__file__).resolve().parent.parent
SMALL = ["--resolution", "32", "--render-res", "64", "--views", "1", "--quiet"]


def generate(args: list[str], threads: int | None) -> None:
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    subprocess.run([sys.executable, "-m", "vdm_mitsuba.cli", "generate", *args], env=env, cwd=REPO, check=True,
                   stdout=subprocess.DEVNULL)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--model", help="a diffusers folder (default: a tiny random one made here)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        model = args.model
        if model is None:
            model = str(folder / "tiny")
            subprocess.run([sys.executable, str(REPO / "scripts" / "make_tiny_model.py"), model], check=True,
                           capture_output=True)
        brushes = {}
        for threads in args.threads:
            out = folder / f"threads_{threads}.exr"
            generate(["A horn++ of a deer", "--model", model, "--iterations", str(args.iterations), "--out", str(out),
                      *SMALL], threads)
            again = folder / f"threads_{threads}_again.exr"
            generate(["--config", str(out.with_suffix(".toml")), "--out", str(again), "--quiet"], None)
            brushes[threads] = read_exr(out)
            remade = np.abs(brushes[threads] - read_exr(again)).max()
            print(f"OMP_NUM_THREADS={threads}: its remake by generate --config in a plain shell differs by "
                  f"{remade:.3g} radii")
        for a, b in combinations(args.threads, 2):
            print(f"{a} against {b} threads: {np.abs(brushes[a] - brushes[b]).max():.3g} radii "
                  f"after {args.iterations} iterations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
