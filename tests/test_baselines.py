"""The paper's optimiser baselines: no preconditioning (lambda 0) and Laplacian regularisation."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vdm_mitsuba.cli import build_parser
from vdm_mitsuba.config import GridConfig, OptimConfig, RenderConfig, RunConfig, resolve_config
from vdm_mitsuba.grid import border_mask, grid_faces, rest_positions
from vdm_mitsuba.laplacian import mesh_laplacian
from vdm_mitsuba.regularize import LaplacianRegularization
from vdm_mitsuba.runs.folder import build_optimisation
from vdm_mitsuba.sobolev import FactorisedSolver
from vdm_mitsuba.step import Step

REPO = Path(__file__).resolve().parents[1]


def test_lambda_zero_is_the_identity():
    r = 12
    rng = np.random.default_rng(0)
    vertices = rest_positions(r) + rng.normal(0, 0.01, (r * r, 3)).astype(np.float32)
    solver = FactorisedSolver(mesh_laplacian("cotangent", rest_positions(r), grid_faces(r)), 0.0, border_mask(r), r)
    b = rng.normal(size=(len(solver.free), 3)).astype(np.float32)
    np.testing.assert_array_equal(solver.solve(b), b)
    np.testing.assert_array_equal(solver.to_differential(vertices), vertices[solver.free])
    np.testing.assert_array_equal(solver.from_differential(vertices[solver.free], vertices), vertices)


@pytest.mark.parametrize("name", ["cotangent", "combinatorial"])
def test_regularisation_adds_the_penalty_and_its_gradient(name):
    r = 10
    v0 = rest_positions(r)
    laplacian = mesh_laplacian(name, v0, grid_faces(r))
    term = LaplacianRegularization(lambda step: (step.vertices[:, 2] * 0.5).sum(), laplacian, v0, 3.0)
    d = np.random.default_rng(1).normal(0, 0.02, v0.shape).astype(np.float32)
    vertices = torch.from_numpy(v0 + d).requires_grad_(True)
    loss = term(Step(iteration=0, iterations=1, vertices=vertices, rendered=torch.zeros(1)))
    ld = laplacian @ d.astype(np.float64)
    assert float(loss.detach()) == pytest.approx(0.5 * (v0 + d)[:, 2].sum() + 3.0 * (ld ** 2).sum(), rel=1e-5)
    loss.backward()
    expected = 2 * 3.0 * (laplacian.T @ ld)
    expected[:, 2] += 0.5
    np.testing.assert_allclose(vertices.grad.numpy(), expected, rtol=1e-4, atol=1e-6)
    rest = torch.from_numpy(v0)
    assert float(term.penalty(rest)) == 0  # the initial grid costs nothing


def test_build_optimisation_wraps_the_loss_only_when_asked():
    def run(**optim):
        config = RunConfig(GridConfig(12), RenderConfig(16, 1), OptimConfig(iterations=2, **optim))
        return build_optimisation(config, lambda step: (step.vertices[:, 2] ** 2).sum())

    assert not isinstance(run().loss_term, LaplacianRegularization)
    regularised = run(lam=0.0, laplacian_reg=5.0)
    assert isinstance(regularised.loss_term, LaplacianRegularization) and regularised.loss_term.weight == 5.0
    regularised.step()  # runs through the loop, renders nothing (the terms never look at images)
    assert regularised.iteration == 1


def test_cli_flag_and_config_field():
    args = build_parser().parse_args(["generate", "a horn", "--out", "x.exr",
                                      "--lambda", "0", "--laplacian-reg", "2.5"])
    assert args.lam == 0 and args.laplacian_reg == 2.5
    config = resolve_config("generate", args.prompt, lam=args.lam, laplacian_reg=args.laplacian_reg)
    assert config.optim.lam == 0 and config.optim.laplacian_reg == 2.5
    assert "laplacian_reg = 2.5" in config.to_toml()
    with pytest.raises(ValueError, match="laplacian_reg"):
        OptimConfig(laplacian_reg=-1.0)


def test_stress_quality_reports_every_variant(capsys):
    spec = importlib.util.spec_from_file_location("stress_quality", REPO / "scripts" / "stress_quality.py")
    stress = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stress)
    threads = torch.get_num_threads()
    try:
        assert stress.main(["--iterations", "3", "--resolution", "12", "--render-res", "16", "--views", "1",
                            "--laplacian-reg", "10", "--json"]) == 0
    finally:
        torch.set_num_threads(threads)
    report = json.loads(capsys.readouterr().out)
    assert list(report["variants"]) == ["lambda 0", "lambda 15", "laplacian reg 10"]
    assert all(0 <= v["self_intersection"] <= 1 and v["faces"] == 2 * 11 ** 2 for v in report["variants"].values())
