"""Cost of one geometry iteration: render forward/backward, Sobolev solve, whole step, memory.

    python scripts/bench_iteration.py [--resolution 512] [--render-res 512] [--views 4] [--repeats 5] [--json]
    python scripts/bench_iteration.py --guidance sd21 [--json]
    python scripts/bench_iteration.py --renderer-threads 2     # the renderer as it ran before: N threads

Medians over --repeats iterations after one warm-up (which compiles Dr.Jit's kernels).
cholespy_solve_s solves the same system with cholespy, the solver the Large Steps authors ship,
for comparison only (it is not a dependency of the package). The benchmark's grid starts flat
(the default zero VDM), which the package solves spectrally (`solver`); spike_solve_s and
spike_cholespy_solve_s time the general, factorised path on the spike pattern's Laplacian.
The renderer runs Dr.Jit on one thread on the CPU (vdm_mitsuba/render.py says why);
--renderer-threads N times it on N instead, as a comparison (its gradients are then not
repeatable).

--guidance sd21 adds the SE-SDS stage (VAE encode, UNet with CFG, VAE backward) with modules
of Stable Diffusion 2.1-base's size holding random weights (the cost does not depend on the
weights), at the paper's settings, then CPU variants, each as a ratio to the paper's settings
measured in the same run. One repeat each: a paper-sized step takes minutes on 2 cores.
"""
import argparse
import json
import resource
import statistics
import time

import numpy as np
import torch

# Times the stages inside one iteration (render, solve, guidance), which the public API does not expose.
from vdm_mitsuba.config import OptimConfig, RenderConfig
from vdm_mitsuba.grid import border_mask, grid_faces, rest_positions, vdm_to_vertices
from vdm_mitsuba.initial import spike_vdm
from vdm_mitsuba.laplacian import mesh_laplacian
from vdm_mitsuba.loop import Optimisation
from vdm_mitsuba.render import sample_cameras
from vdm_mitsuba.sobolev import sobolev_solver


def cholespy_solver(solver):
    """A cholespy solve of ``solver``'s free block (benchmark only)."""
    from cholespy import CholeskySolverF, MatrixType

    m = solver.free_block.tocoo()
    chol = CholeskySolverF(m.shape[0], torch.from_numpy(m.row.astype(np.int32)),
                           torch.from_numpy(m.col.astype(np.int32)),
                           torch.from_numpy(m.data.astype(np.float64)), MatrixType.COO)

    def solve(b):
        x = torch.zeros_like(b)
        chol.solve(b, x)
        return x

    return solve


def timed(fn, repeats):
    times = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])


def sd21_sized_sds(seed: int = 0, dtype: torch.dtype = torch.float32, device: str = "cpu"):
    """SDS over SD 2.1-base-shaped UNet and VAE with random weights and random text embeddings;
    the modules in ``dtype`` on ``device``, as load_components gives them."""
    from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel

    from vdm_mitsuba.guidance import SDS, DiffusionComponents

    torch.manual_seed(seed)
    unet = UNet2DConditionModel(
        sample_size=64, layers_per_block=2, block_out_channels=(320, 640, 1280, 1280),
        down_block_types=("CrossAttnDownBlock2D",) * 3 + ("DownBlock2D",),
        up_block_types=("UpBlock2D",) + ("CrossAttnUpBlock2D",) * 3,
        cross_attention_dim=1024, attention_head_dim=(5, 10, 20, 20), use_linear_projection=True)
    vae = AutoencoderKL(block_out_channels=(128, 256, 512, 512), down_block_types=("DownEncoderBlock2D",) * 4,
                        up_block_types=("UpDecoderBlock2D",) * 4, layers_per_block=2, latent_channels=4,
                        sample_size=512)
    scheduler = DDPMScheduler(beta_schedule="scaled_linear", beta_start=0.00085, beta_end=0.012)
    for module in (unet, vae):
        module.to(device, dtype).eval().requires_grad_(False)
    parts = DiffusionComponents(unet=unet, vae=vae, text_encoder=None, tokenizer=None, scheduler=scheduler)
    return SDS(parts, torch.randn(2, 77, 1024, generator=torch.Generator().manual_seed(seed)), 100.0)


def guidance_stages(sds, views: int, resolution: int) -> dict:
    """Seconds for one SDS step's stages on (views, resolution^2) normal maps."""
    normals = torch.rand(views, resolution, resolution, 3, requires_grad=True)
    generator = torch.Generator().manual_seed(0)
    start = time.perf_counter()
    latents = sds.encode(normals, generator)
    encoded = time.perf_counter()
    grad, _ = sds.latent_grad(latents.detach(), generator, 0.0)
    unet_done = time.perf_counter()
    from vdm_mitsuba.guidance import distillation_loss

    distillation_loss(latents, grad).backward()
    done = time.perf_counter()
    return {"vae_encode_s": encoded - start, "unet_cfg_s": unet_done - encoded, "vae_backward_s": done - unet_done,
            "guidance_s": done - start}


def bench_guidance(views: int, render_res: int) -> dict:
    """The paper's settings, then CPU variants as ratios of their guidance_s to the paper's."""
    sds = sd21_sized_sds()
    paper = guidance_stages(sds, views, render_res)
    variants = {}
    sds.unet.to(memory_format=torch.channels_last)
    sds.vae.to(memory_format=torch.channels_last)
    variants["channels_last"] = guidance_stages(sds, views, render_res)["guidance_s"]
    sds.unet.to(memory_format=torch.contiguous_format)
    sds.vae.to(memory_format=torch.contiguous_format)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        variants["bf16_autocast"] = guidance_stages(sds, views, render_res)["guidance_s"]
    variants["one_view"] = guidance_stages(sds, 1, render_res)["guidance_s"]
    sds.resolution = 256  # encode at 256 px (32x32 latents) instead of upsampling to 512
    variants["render_256"] = guidance_stages(sds, views, 256)["guidance_s"]
    variants["one_view_render_256"] = guidance_stages(sds, 1, 256)["guidance_s"]
    del sds
    # generate --precision bf16: the modules themselves in bf16
    variants["precision_bf16"] = guidance_stages(sd21_sized_sds(dtype=torch.bfloat16), views, render_res)["guidance_s"]
    return {"guidance_paper": {k: round(v, 2) for k, v in paper.items()},
            "guidance_variants_ratio": {k: round(v / paper["guidance_s"], 3) for k, v in variants.items()}}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--render-res", type=int, default=512)
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--guidance", choices=["none", "sd21"], default="none",
                        help="also time the SE-SDS stage with SD 2.1-base-sized modules")
    parser.add_argument("--renderer-threads", type=int, default=1,
                        help="Dr.Jit threads for the renderer (the package uses 1; more for comparison)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()

    target = torch.full((args.views, args.render_res, args.render_res, 3), 0.5)
    laplacian = mesh_laplacian("cotangent", rest_positions(args.resolution), grid_faces(args.resolution))
    run = Optimisation(rest_positions(args.resolution), args.resolution,
                       lambda step: ((step.normals - target) ** 2).mean(),
                       OptimConfig(iterations=10 ** 6), RenderConfig(resolution=args.render_res, views=args.views),
                       laplacian)
    if args.renderer_threads != 1:
        import drjit as dr

        dr.set_thread_count(args.renderer_threads)
    cameras = sample_cameras(np.random.default_rng(0), args.views)
    vertices = torch.from_numpy(run.vertices).requires_grad_(True)
    state = {}

    def forward():
        state["loss"] = ((run.renderer.render(vertices, cameras, seed=1) - target) ** 2).mean()

    def forward_backward():
        forward()
        state["loss"].backward()

    render_forward = timed(forward, args.repeats)
    render_total = timed(forward_backward, args.repeats)
    rhs = np.random.default_rng(1).normal(size=(len(run.solver.free), 3)).astype(np.float32)
    solve = timed(lambda: run.solver.solve(rhs), args.repeats)
    iteration = timed(run.step, args.repeats)
    peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # before cholespy's own factor
    chol = cholespy_solver(run.solver)
    rhs_torch = torch.from_numpy(rhs)
    cholespy_solve = timed(lambda: chol(rhs_torch), args.repeats)
    spike = vdm_to_vertices(spike_vdm(args.resolution))
    spike_solver = sobolev_solver(mesh_laplacian("cotangent", spike, grid_faces(args.resolution)), run.optim.lam,
                                  border_mask(args.resolution), args.resolution)
    spike_solve = timed(lambda: spike_solver.solve(rhs), args.repeats)
    spike_chol = cholespy_solver(spike_solver)
    spike_cholespy_solve = timed(lambda: spike_chol(rhs_torch), args.repeats)
    result = {
        "resolution": args.resolution, "render_resolution": args.render_res, "views": args.views,
        "renderer_threads": args.renderer_threads,
        "render_forward_s": round(render_forward, 4),
        "render_backward_s": round(render_total - render_forward, 4),
        "solver": type(run.solver).__name__,
        "solve_s": round(solve, 4),
        "cholespy_solve_s": round(cholespy_solve, 4),
        "spike_solver": type(spike_solver).__name__,
        "spike_solve_s": round(spike_solve, 4),
        "spike_cholespy_solve_s": round(spike_cholespy_solve, 4),
        "iteration_s": round(iteration, 4),
        "peak_rss_mb": round(peak_rss_mb, 1),
    }
    if args.guidance == "sd21":
        result.update(bench_guidance(args.views, args.render_res))
    print(json.dumps(result) if args.json else "\n".join(f"{k:>20}: {v}" for k, v in result.items()))


if __name__ == "__main__":
    main()
