"""Mesh quality under noisy guidance: self-intersections without preconditioning, with it, and regularised.

    python scripts/stress_quality.py [--iterations 300] [--resolution 128] [--render-res 128] [--json]

No diffusion model: the loss term's gradient on the rendered normal maps is seeded Gaussian
noise, new every iteration, scaled like score distillation's (its norm over the batch is
``--grad-norm``, about what SDS on the tiny model gives, at any render size). Pure noise is the
part of SDS that makes meshes tangle; the three variants of the paper's comparison run through
the same loop (jobs.build_optimisation, the release's uniform Adam, lr and clip) from a flat grid:

  lambda 0       plain gradient steps on the vertices (Paint-it / Text2Mesh-like)
  lambda 15      Sobolev preconditioning, the paper's (Nicolet et al. 2021)
  laplacian reg  lambda 0 plus W * sum |L (v - v0)|^2 in the loss (vdm_mitsuba.regularize),
                 for each weight W given: a weak one tangles, a strong one also holds the mesh still

It prints each variant's mesh self-intersection ratio (PyMeshLab's faces, the paper's measure), flipped
faces and displacement range; the paper's ordering is lambda 15 lowest.
"""
import argparse
import json
import sys
import time

import torch

# Feeds the optimisers a synthetic loss term with controlled noise: below the public API, by design.
from vdm_mitsuba.config import GridConfig, OptimConfig, RenderConfig, RunConfig
from vdm_mitsuba.evaluation import geometry_figures
from vdm_mitsuba.runs.folder import build_optimisation
from vdm_mitsuba.step import Step


class NoiseGuidance:
    """A loss term whose gradient w.r.t. ``step.normals`` (N, R, R, 3) is Gaussian noise of total norm
    ``grad_norm``, drawn from ``step.generator`` (so each iteration's noise is seeded)."""

    def __init__(self, grad_norm: float):
        self.grad_norm = grad_norm

    def __call__(self, step: Step) -> torch.Tensor:
        normals = step.normals
        noise = torch.randn(normals.shape, generator=step.generator)
        noise *= self.grad_norm / noise.norm()
        return (normals * noise.to(normals.device)).sum()


def variants(weights: list[float]) -> dict[str, dict]:
    """Optimiser settings per variant name: lambda 0, lambda 15, then lambda 0 regularised by each weight."""
    named = {"lambda 0": {"lam": 0.0}, "lambda 15": {"lam": 15.0}}
    return named | {f"laplacian reg {w:g}": {"lam": 0.0, "laplacian_reg": w} for w in weights}


def run_variant(args, optim: dict) -> dict:
    config = RunConfig(grid=GridConfig(resolution=args.resolution),
                       render=RenderConfig(resolution=args.render_res, views=args.views),
                       optim=OptimConfig(iterations=args.iterations, seed=args.seed, **optim))
    start = time.perf_counter()
    run = build_optimisation(config, NoiseGuidance(args.grad_norm))
    run.run()
    row = geometry_figures(run.vdm())
    return {"seconds": round(time.perf_counter() - start, 1), **{k: row[k] for k in (
        "self_intersection", "self_intersecting_faces", "flipped", "flipped_faces", "faces", "range")}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--resolution", type=int, default=128, help="grid (VDM) pixels per side")
    parser.add_argument("--render-res", type=int, default=128, help="normal-map pixels per side")
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--grad-norm", type=float, default=250.0,
                        help="norm of the noise gradient over the whole batch of normal maps")
    parser.add_argument("--laplacian-reg", type=float, nargs="+", default=[10.0, 100.0],
                        help="weights W of the regularised variants (default 10 100)")
    parser.add_argument("--seed", type=int, default=201)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON only")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # the noise term is tiny; Dr.Jit and the solver use the cores

    start = time.perf_counter()
    results = {name: run_variant(args, optim) for name, optim in variants(args.laplacian_reg).items()}
    settings = {k: getattr(args, k) for k in ("iterations", "resolution", "render_res", "views", "grad_norm",
                                               "laplacian_reg", "seed")}
    report = {"settings": settings, "seconds": round(time.perf_counter() - start, 1), "variants": results}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{'variant':<22} {'self-intersection':>18} {'flipped':>10} {'z range':>18} {'seconds':>8}")
    for name, r in results.items():
        z = r["range"]["z"]
        print(f"{name:<22} {100 * r['self_intersection']:>16.2f} % {100 * r['flipped']:>8.2f} % "
              f"{z[0]:>+8.3f} .. {z[1]:+.3f} {r['seconds']:>8.1f}")
    print(f"total {report['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
