"""The GPU path in one command: prints one JSON object (docs/gpu.md records its figures).

    python scripts/gpu_check.py                      # on one CUDA GPU (minutes: not measured yet)
    python scripts/gpu_check.py --device cpu --grid 16 --fit-resolution 16 --fit-iterations 3 \\
        --tiny-iterations 2 --sd21-iterations 0      # the same code on the CPU path, seconds

doctor : what ``vdm-mitsuba doctor`` finds (LLVM, Mitsuba's variants, models, Blender, disk...).
render : Mitsuba's variant for --device against llvm on the same mesh (the leaning bump's grid)
         and cameras: normal maps and vertex gradients, max and mean absolute difference.
fit    : ``fit --device`` on scenes/leaning_bump.exr: distance to it, self-intersection, time.
tiny   : ``generate`` with the tiny random model: seconds per iteration.
sd21   : ``generate`` at the paper's settings (512 px grid and renders, 4 views, SE-SDS with
         CFG 100) with Stable Diffusion 2.1-base-sized random modules in --precision (fp32 by
         default, as generate runs them; bf16, or fp16 on CUDA, opt-in): seconds per iteration,
         the projection to 10,000 iterations against the paper's 40 minutes on an RTX 4090, and
         the peak memory (GPU: torch's peak allocation; CPU: RSS).
Seeded CUDA runs do not repeat bit for bit (order-free atomic sums), so nothing here compares
two CUDA runs for equality.
"""
import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from vdm_mitsuba.diffusion import PRECISIONS

REPO = Path(__file__).resolve().parent.parent
PAPER_MINUTES = 40.0  # 10,000 iterations on one RTX 4090 (paper)


def render_check(device: str, grid: int, render_res: int) -> dict:
    """The renderer on ``device`` against llvm: same vertices, cameras and sampler seed."""
    from make_scenes import leaning_bump

    from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
    from vdm_mitsuba.render import NormalRenderer, sample_cameras
    from vdm_mitsuba.vdm import resample

    vertices = vdm_to_vertices(resample(leaning_bump(), grid))
    cameras = sample_cameras(np.random.default_rng(0), 4)
    weights = torch.from_numpy(np.random.default_rng(1).random((4, render_res, render_res, 3), np.float32))
    out = {}
    for name, where in (("reference", "cpu"), ("device", device)):
        renderer = NormalRenderer(grid_faces(grid), len(vertices), render_res, 4, device=where)
        v = torch.from_numpy(vertices).to(where).requires_grad_(True)
        normals = renderer.render(v, cameras, seed=3)
        (normals * weights.to(where)).sum().backward()
        out[name] = normals.detach().cpu().numpy(), v.grad.cpu().numpy()
    (n0, g0), (n1, g1) = out["reference"], out["device"]
    return {"grid": grid, "render_resolution": render_res,
            "normals_max_diff": float(np.abs(n1 - n0).max()), "normals_mean_diff": float(np.abs(n1 - n0).mean()),
            "gradient_max_diff": float(np.abs(g1 - g0).max()), "gradient_max": float(np.abs(g0).max())}


def fit_check(device: str, resolution: int, iterations: int, folder: Path) -> dict:
    from vdm_mitsuba.api import fit_from_config
    from vdm_mitsuba.config import FitConfig, GridConfig, OptimConfig, RenderConfig, RunConfig
    from vdm_mitsuba.runs.folder import RunFolder

    config = RunConfig(grid=GridConfig(resolution=resolution), render=RenderConfig(resolution=256, device=device),
                       optim=OptimConfig(iterations=iterations, lr=0.03),
                       fit=FitConfig(str(REPO / "scenes" / "leaning_bump.exr")))
    start = time.perf_counter()
    info = fit_from_config(config, RunFolder(folder / "fit.exr")).info
    return {"resolution": resolution, "iterations": iterations, "mean_distance": info["distance"]["mean"],
            "max_distance": info["distance"]["max"], "self_intersection": info["self_intersection"],
            "wall_s": round(time.perf_counter() - start, 2)}


def generate_timing(loss, config, folder: Path, name: str) -> dict:
    """Runs ``generate``'s loop and writing (jobs.run_job) and times it per iteration."""
    from vdm_mitsuba.runs.folder import RunFolder, run_job

    if torch.cuda.is_available():
        torch.cuda.reset_peak_memory_stats()
    start = time.perf_counter()
    run_job(config, loss, RunFolder(folder / f"{name}.exr"))
    per_iteration = (time.perf_counter() - start) / config.optim.iterations
    result = {"iterations": config.optim.iterations, "s_per_iteration": round(per_iteration, 4),
              "projected_10000_min": round(per_iteration * 10000 / 60, 1), "paper_10000_min": PAPER_MINUTES}
    if config.render.device == "cuda":
        result["peak_gpu_mb"] = round(torch.cuda.max_memory_allocated() / 2 ** 20, 1)
    else:
        result["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return result


def tiny_check(device: str, iterations: int, folder: Path) -> dict:
    from vdm_mitsuba.config import GridConfig, GuidanceConfig, OptimConfig, RenderConfig, RunConfig
    from vdm_mitsuba.guidance import load_components, make_guidance, model_dtype

    model = folder / "tiny"
    subprocess.run([sys.executable, str(REPO / "scripts" / "make_tiny_model.py"), str(model)], check=True,
                   capture_output=True)
    config = RunConfig(grid=GridConfig(resolution=64), render=RenderConfig(resolution=64, device=device),
                       optim=OptimConfig(iterations=iterations), guidance=GuidanceConfig("a horn", model=str(model)))
    parts = load_components(str(model), device, model_dtype(config.guidance.precision))
    return generate_timing(make_guidance("se-sds", parts, "a horn"), config, folder, "tiny")


def sd21_check(device: str, iterations: int, precision: str, folder: Path) -> dict:
    from bench_iteration import sd21_sized_sds

    from vdm_mitsuba.config import GuidanceConfig, OptimConfig, RenderConfig, RunConfig
    from vdm_mitsuba.guidance import model_dtype

    config = RunConfig(render=RenderConfig(device=device), optim=OptimConfig(iterations=iterations),
                       guidance=GuidanceConfig("random SD 2.1-sized modules", precision=precision))
    dtype = model_dtype(config.guidance.precision)
    return {"dtype": str(dtype).removeprefix("torch."),
            **generate_timing(sd21_sized_sds(dtype=dtype, device=device), config, folder, "sd21")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", choices=["cuda", "cpu"], default="cuda")
    parser.add_argument("--grid", type=int, default=128, help="grid of the render comparison (default 128)")
    parser.add_argument("--render-res", type=int, default=256, help="pixels per view of the render comparison")
    parser.add_argument("--fit-resolution", type=int, default=128)
    parser.add_argument("--fit-iterations", type=int, default=1000)
    parser.add_argument("--tiny-iterations", type=int, default=50)
    parser.add_argument("--sd21-iterations", type=int, default=50, help="0 leaves the SD 2.1-sized run out")
    parser.add_argument("--precision", choices=PRECISIONS, default="fp32",
                        help="the SD 2.1-sized run's UNet and VAE (default fp32, generate's default)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(REPO / "scripts"))
    from vdm_mitsuba.backend import check_device, configure_llvm
    from vdm_mitsuba.doctor import as_json, findings
    from vdm_mitsuba.errors import exit_status

    def work() -> int:
        configure_llvm()  # the llvm reference renders in the same process
        check_device(args.device)
        report = {"device": args.device,
                  "gpu": torch.cuda.get_device_name() if args.device == "cuda" else None, "doctor": as_json(findings())}
        with tempfile.TemporaryDirectory() as folder:
            report["render"] = render_check(args.device, args.grid, args.render_res)
            report["fit"] = fit_check(args.device, args.fit_resolution, args.fit_iterations, Path(folder))
            report["tiny"] = tiny_check(args.device, args.tiny_iterations, Path(folder))
            if args.sd21_iterations:
                report["sd21"] = sd21_check(args.device, args.sd21_iterations, args.precision, Path(folder))
        print(json.dumps(report, indent=2))
        return 0

    return exit_status("gpu_check", work, "rerun it", "nothing was recorded", parser)


if __name__ == "__main__":
    sys.exit(main())
