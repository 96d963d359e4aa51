"""Peak memory of ``generate`` at the paper's settings on the CPU, with SD 2.1-base-sized modules.

    python scripts/bench_memory.py [--iterations 1] [--json]

Runs generate's loop and writing (jobs.run_and_write: 512 px grid, 4 views at 512 px, SE-SDS
with CFG 100, fp32, the default precision) over modules of Stable Diffusion
2.1-base's size with random weights (bench_iteration.sd21_sized_sds; memory does not depend on
the weights), each variant in a fresh process, and reports its peak resident memory:

- ``vae_levers_on``: the package as it runs (the VAE encodes one view at a time and
  recomputes its activations in backward instead of keeping them);
- ``vae_levers_off``: the same with both levers off, as before them.
About two minutes of CPU per iteration and variant on 2 cores.

Measured on the 2-core, 24 GB machine (1 iteration, shared CPU, so the times are not clean):
levers on, peak 7,597 MB (modules 4,048 MB), 291 s; levers off, already 16,338 MB peak when
stopped part-way through its iteration (scripts/bench_iteration.py --guidance sd21 peaked at
19 GB before the levers).
"""
import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VARIANTS = ("vae_levers_on", "vae_levers_off")


def measure(variant: str, iterations: int) -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_iteration import sd21_sized_sds

    from vdm_mitsuba.config import GuidanceConfig, OptimConfig, RunConfig
    from vdm_mitsuba.runs.folder import RunFolder, run_job

    sds = sd21_sized_sds()
    if variant == "vae_levers_off":
        sds.vae.disable_gradient_checkpointing()
        sds.vae.disable_slicing()
    modules_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    config = RunConfig(optim=OptimConfig(iterations=iterations), guidance=GuidanceConfig("random SD 2.1-sized modules"))
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        run_job(config, sds, RunFolder(Path(folder) / "brush.exr"))
        wall = time.perf_counter() - start
    return {"variant": variant, "iterations": iterations, "modules_rss_mb": round(modules_mb),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "s_per_iteration": round(wall / iterations, 1)}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=1)
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--one", choices=VARIANTS, help=argparse.SUPPRESS)  # the child process
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    if args.one:
        print(json.dumps(measure(args.one, args.iterations)))
        return
    results = []
    for variant in args.variants:
        child = subprocess.run([sys.executable, __file__, "--one", variant, "--iterations", str(args.iterations)],
                               check=True, capture_output=True, text=True)
        results.append(json.loads(child.stdout.strip().splitlines()[-1]))
        if not args.json:
            print(json.dumps(results[-1]), flush=True)
    if args.json:
        print(json.dumps({"results": results}))


if __name__ == "__main__":
    main()
