"""``fit`` recovers a known VDM with an overhanging lateral displacement."""
import numpy as np

from vdm_mitsuba.api import fit_from_config
from vdm_mitsuba.config import COMMANDS, FitConfig, GridConfig, OptimConfig, RenderConfig, RunConfig
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.exchange.meshes import write_ply
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import symmetric_surface_distance
from vdm_mitsuba.runs.folder import RunFolder
from vdm_mitsuba.vdm import pixel_positions, zero_border


def leaning_bump(resolution):
    """A bump leaning towards +X: up to 0.35 radii sideways, folding over on its far side."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    g = np.exp(-(x * x + y * y) / 0.35 ** 2)
    return zero_border(np.stack([0.35 * g * g, 0 * g, 0.5 * g], axis=-1).astype(np.float32))


def has_overhang(vdm):
    """True if some row's displaced x positions are not increasing (the surface folds over)."""
    x = pixel_positions(vdm.shape[0])[..., 0] + vdm[..., 0]
    return bool((np.diff(x, axis=1) < 0).any())


def distance(vdm, target):
    displaced = np.linalg.norm(target, axis=-1).ravel() > 1e-3
    faces = grid_faces(target.shape[0])
    return symmetric_surface_distance((vdm_to_vertices(vdm), faces), (vdm_to_vertices(target), faces),
                                      displaced, displaced)


LAM, NORMAL_SPACE = COMMANDS["fit"].defaults["optim"]["lam"], COMMANDS["fit"].defaults["render"]["normal_space"]


def fit(tmp_path, target, match, iterations, lr, resolution=32, views=4):
    """fit_from_config at fit's own lambda and normal space, on small renders."""
    config = RunConfig(grid=GridConfig(resolution=resolution),
                       render=RenderConfig(resolution=64, views=views, normal_space=NORMAL_SPACE),
                       optim=OptimConfig(iterations=iterations, lr=lr, lam=LAM),
                       fit=FitConfig(str(target), match, method="optimise"))
    return fit_from_config(config, RunFolder(tmp_path / f"fit_{match}.exr")).info["distance"]


def test_fit_recovers_an_overhanging_lateral_displacement(tmp_path):
    target = leaning_bump(32)
    assert has_overhang(target) and target[..., 0].max() > 0.3
    write_exr(tmp_path / "target.exr", target)
    heightfield = target * [0, 0, 1]  # the best a height map could do: no lateral displacement
    baseline = distance(heightfield, target)
    fitted = fit(tmp_path, tmp_path / "target.exr", "both", iterations=300, lr=0.03)
    # Stated bound for this 32x32, 300-iteration run: mean under 0.003 radii, max under 0.05,
    # and far closer than a height map gets (which misses the overhang by about 0.2 radii).
    assert fitted["mean"] < 0.003 and fitted["max"] < 0.05, fitted
    assert fitted["max"] < 0.25 * baseline["max"], (fitted, baseline)
    assert (tmp_path / "fit_both.toml").read_text().count("[fit]") == 1


def test_normal_maps_alone_pull_the_surface_to_the_target(tmp_path):
    """The renderer's gradients do the work: no surface term, only normal maps compared."""
    target = leaning_bump(32)
    write_exr(tmp_path / "target.exr", target)
    flat = distance(0 * target, target)
    fitted = fit(tmp_path, tmp_path / "target.exr", "normals", iterations=200, lr=0.01)
    assert fitted["mean"] < 0.2 * flat["mean"], (fitted, flat)


def test_fit_on_a_mesh_uses_its_surface(tmp_path):
    target = leaning_bump(48)
    write_ply(tmp_path / "bump.ply", vdm_to_vertices(target), grid_faces(48))
    fitted = fit(tmp_path, tmp_path / "bump.ply", "surface", iterations=300, lr=0.03, views=2)
    assert fitted["mean"] < 0.003 and fitted["max"] < 0.07, fitted


def test_a_coarse_to_fine_fit_resumes_bit_for_bit_across_its_levels(tmp_path):
    import pytest

    import vdm_mitsuba as vm

    write_exr(tmp_path / "target.exr", leaning_bump(16))
    options = dict(resolution=16, render_res=16, views=1, iterations=6, coarse_res=8)  # levels: 8 to 3, 16 to 6
    whole = vm.fit(tmp_path / "target.exr", **options)
    assert not np.array_equal(whole.vdm, vm.fit(tmp_path / "target.exr", **{**options, "coarse_res": 0}).vdm)
    for stop_at in (2, 3, 4):  # inside the coarse level, at its end, inside the final one
        out = tmp_path / f"stopped_{stop_at}.exr"
        with pytest.raises(vm.Interrupted) as stopped:
            vm.fit(tmp_path / "target.exr", out=out, callback=lambda i, loss, brush, stop_at=stop_at: i < stop_at,
                   **options)
        assert stopped.value.brush.vdm.shape == (16, 16, 3)  # the brush so far at the final resolution
        resumed = vm.fit(tmp_path / "target.exr", out=out, resume=True, **options)
        assert np.array_equal(resumed.vdm, whole.vdm), stop_at


def test_fit_may_look_from_below_the_plane_and_generate_may_not():
    import pytest

    from vdm_mitsuba.config import resolve_config
    from vdm_mitsuba.errors import InputError

    assert resolve_config("fit", "target.ply", elevation_min=-20.0).render.elevation[0] < 0
    with pytest.raises(InputError, match="elevation_min = -20.0: expected at least 0 degrees for generate"):
        resolve_config("generate", "a horn", elevation_min=-20.0)


def test_the_sampled_surface_term_pulls_only_its_samples_and_repeats_per_seed():
    import torch

    from vdm_mitsuba.fitting.match import SurfaceMatch
    from vdm_mitsuba.step import Step

    rng = np.random.default_rng(0)
    points, grid = rng.normal(size=(500, 3)).astype(np.float32), rng.normal(size=(400, 3)).astype(np.float32)

    def gradient(samples, seed):
        vertices = torch.from_numpy(grid).requires_grad_(True)
        SurfaceMatch(points, samples)(Step(iteration=0, iterations=1, vertices=vertices,
                                           generator=torch.Generator().manual_seed(seed))).backward()
        return vertices.grad.numpy()

    pulled = (gradient(30, 1) != 0).any(axis=1).sum()
    assert 0 < pulled <= 60  # 30 drawn grid vertices, and the nearest ones of 30 drawn target points
    assert (gradient(0, 1) != 0).any(axis=1).sum() > 300  # all of them: nearly every vertex is pulled
    assert np.array_equal(gradient(30, 1), gradient(30, 1)) and not np.array_equal(gradient(30, 1), gradient(30, 2))


def test_the_surface_term_repeats_bit_for_bit_where_many_points_share_a_vertex():
    import torch

    from vdm_mitsuba.fitting.match import SurfaceMatch
    from vdm_mitsuba.step import Step

    rng = np.random.default_rng(0)
    points, grid = rng.normal(size=(40000, 3)).astype(np.float32), rng.normal(size=(2000, 3)).astype(np.float32)
    term = SurfaceMatch(points)

    def loss_and_gradient():
        vertices = torch.from_numpy(grid).requires_grad_(True)
        loss = term(Step(iteration=0, iterations=1, vertices=vertices, generator=torch.Generator().manual_seed(0)))
        loss.backward()
        return float(loss.detach()), vertices.grad.numpy()

    first = loss_and_gradient()
    assert all(np.array_equal(first[1], loss_and_gradient()[1]) for _ in range(10))
    # the nearest-point sums, computed plainly
    from scipy.spatial import cKDTree
    to_target = ((grid - points[cKDTree(points).query(grid)[1]]) ** 2).sum(1).mean()
    to_grid = ((points - grid[cKDTree(grid).query(points)[1]]) ** 2).sum(1).mean()
    assert np.isclose(first[0], to_target + to_grid, rtol=1e-5)
