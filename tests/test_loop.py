"""The loop's region mask (exact zeros outside while it holds, grey values as the release forms
them, release, resume across it) and its skipping of non-finite gradients."""
import numpy as np
import pytest
import torch

from vdm_mitsuba.config import OptimConfig, RenderConfig
from vdm_mitsuba.errors import NonFiniteGradients
from vdm_mitsuba.grid import grid_faces, rest_positions
from vdm_mitsuba.laplacian import mesh_laplacian
from vdm_mitsuba.loop import Level, Optimisation, Schedule, coarse_to_fine
from vdm_mitsuba.vdm import pixel_positions

RES = 16


def pull_up(step):
    """A loss that wants every vertex higher: it moves the whole free grid."""
    return -step.vertices[:, 2].sum() + 0 * step.normals.sum()


def laplacian_of(vertices0):
    return mesh_laplacian("cotangent", vertices0, grid_faces(RES))


def square_mask():
    x, y = np.moveaxis(pixel_positions(RES), -1, 0)
    mask = ((np.abs(x) < 0.5) & (np.abs(y) < 0.5)).astype(np.float32)
    mask[(np.abs(x) < 0.6) & (np.abs(y) < 0.6) & (mask == 0)] = 0.5  # a grey rim
    return mask.ravel()


def run(iterations, mask_ratio, steps=None, state=None):
    opt = Optimisation(rest_positions(RES), RES, pull_up, OptimConfig(iterations=iterations, lr=0.01),
                       RenderConfig(resolution=16, views=1), laplacian_of(rest_positions(RES)),
                           square_mask(), mask_ratio)
    if state is not None:
        opt.load_state_dict(state)
    for _ in range(steps if steps is not None else iterations - opt.iteration):
        opt.step()
    return opt


def test_black_mask_region_stays_exactly_at_rest_while_the_mask_holds():
    opt = run(4, mask_ratio=1.0)
    black = square_mask() == 0
    moved = np.abs(opt.vertices - rest_positions(RES)).max(axis=1)
    assert moved[black].max() == 0.0
    assert moved[square_mask() == 1].min() > 0 and moved[square_mask() == 0.5].max() > 0


def test_mask_released_after_its_share_and_resume_across_the_release():
    whole = run(6, mask_ratio=0.5)
    assert not whole.masked
    black = square_mask() == 0
    assert np.abs(whole.vertices - rest_positions(RES))[black & ~border(RES)].max() > 0, "free after release"
    first = run(6, mask_ratio=0.5, steps=2)
    resumed = run(6, mask_ratio=0.5, state=first.state_dict())
    assert np.array_equal(resumed.vertices, whole.vertices)
    after = run(6, mask_ratio=0.5, steps=4)  # a checkpoint taken after the release
    assert np.array_equal(run(6, mask_ratio=0.5, state=after.state_dict()).vertices, whole.vertices)


def border(res):
    ring = np.zeros((res, res), bool)
    ring[0], ring[-1], ring[:, 0], ring[:, -1] = True, True, True, True
    return ring.ravel()



def linear_loss(weights, poisoned=()):
    """sum(weights * vertices): a constant gradient ``weights`` (V, 3); NaN at iterations ``poisoned``."""
    w = torch.from_numpy(weights)

    def loss(step):
        scale = float("nan") if step.iteration in poisoned else 1.0
        return (w * step.vertices).sum() * scale
    return loss


def test_masked_steps_match_a_hand_computed_reference():
    """Three steps with a grey mask against dense numpy: the gradient reaching u is the masked one
    (and that is what is clipped), and the positions follow u_init + (u - u_init) * mask formed
    from the unmasked u each time (the release's gen_inverse.py), black and border pinned."""
    lam, lr, clip = 15.0, 0.05, 0.05
    weights = np.random.default_rng(0).normal(size=(RES * RES, 3)).astype(np.float32)
    v0 = rest_positions(RES)
    v0[:, 2] = 0.1 * np.sin(3 * v0[:, 0])
    mask = square_mask()
    opt = Optimisation(v0, RES, linear_loss(weights), OptimConfig(iterations=4, lr=lr, lam=lam, grad_clip=clip),
                       RenderConfig(resolution=16, views=1), laplacian_of(v0), mask, 1.0)
    opt.step(), opt.step(), opt.step()

    free = np.flatnonzero(~(border(RES) | (mask <= 0)))
    pinned = np.setdiff1d(np.arange(RES * RES), free)
    system = np.eye(RES * RES) + lam * mesh_laplacian("cotangent", v0, grid_faces(RES)).toarray()
    ff, fp = system[np.ix_(free, free)], system[np.ix_(free, pinned)]
    u_init = ff @ v0[free] + fp @ v0[pinned]
    u, m, s = u_init.copy(), np.zeros_like(u_init), np.zeros_like(u_init)
    for t in (1, 2, 3):
        g = mask[free, None] * np.linalg.solve(ff, weights[free].astype(np.float64))
        g *= min(1.0, clip / np.linalg.norm(g))
        m, s = 0.9 * m + 0.1 * g, 0.999 * s + 0.001 * g * g
        u -= lr * (m / (1 - 0.9 ** t)) / (np.sqrt(s.max() / (1 - 0.999 ** t)) + 1e-8)
    expected = v0.astype(np.float64)
    expected[free] = np.linalg.solve(ff, u_init + (u - u_init) * mask[free, None] - fp @ v0[pinned])
    assert np.abs(expected - v0).max() > 1e-3
    np.testing.assert_allclose(opt.vertices, expected, atol=2e-6)


def test_a_non_finite_gradient_skips_the_step_and_is_counted_and_resumed():
    weights = np.random.default_rng(1).normal(size=(RES * RES, 3)).astype(np.float32)
    config = OptimConfig(iterations=5, lr=0.01)

    def optimisation(poisoned):
        return Optimisation(rest_positions(RES), RES, linear_loss(weights, poisoned), config,
                            RenderConfig(resolution=16, views=1), laplacian_of(rest_positions(RES)))

    poisoned = optimisation({1, 3})
    poisoned.step()
    before = poisoned.state_dict()
    assert np.isnan(poisoned.step())
    after = poisoned.state_dict()
    assert after["iteration"] == 2 and poisoned.skipped == [1]
    for key in ("u", "adam_m", "adam_v", "adam_t"):
        np.testing.assert_array_equal(after[key], before[key])
    resumed = optimisation({1, 3})
    resumed.load_state_dict(after)
    poisoned.run(), resumed.run()
    assert poisoned.skipped == resumed.skipped == [1, 3]
    assert np.isfinite(poisoned.vertices).all()
    np.testing.assert_array_equal(resumed.vertices, poisoned.vertices)


def test_most_recent_steps_skipped_stops_the_run():
    weights = np.ones((RES * RES, 3), np.float32)
    opt = Optimisation(rest_positions(RES), RES, linear_loss(weights, range(3, 100)), OptimConfig(iterations=100),
                       RenderConfig(resolution=16, views=1), laplacian_of(rest_positions(RES)))
    with pytest.raises(NonFiniteGradients) as raised:
        opt.run()
    assert str(raised.value) == ("11 of the last 20 iterations had a non-finite (NaN or Inf) gradient and were "
                                 "skipped, the last at iteration 13; with precision='fp16' or precision='bf16', "
                                 "use precision='fp32'")
    assert opt.iteration == 3 + 11


def test_the_kept_normal_maps_are_the_ones_the_loss_saw():
    """Snapshot PNGs come from last_normals: in the default (release) space the flat grid shows
    its first camera's clip-space colour, not world space's (0.5, 0.5, 1)."""
    seen = []

    def loss(step):
        seen.append(step.normals.detach().clone())
        return step.normals.sum()

    opt = Optimisation(rest_positions(RES), RES, loss, OptimConfig(iterations=2), RenderConfig(resolution=16, views=2),
                       laplacian_of(rest_positions(RES)))
    opt.step()
    assert torch.equal(opt.last_normals, seen[0])
    centre = opt.last_normals[:, 8, 8]
    assert torch.allclose(centre[0], centre[1]) and not torch.allclose(centre[0], torch.tensor([0.5, 0.5, 1.0]))


def test_coarse_to_fine_levels_double_the_grid_and_split_the_iterations():
    assert coarse_to_fine(128, 256, 1000, 0, 0.5) == [Level(128, 256, 1000)]
    assert coarse_to_fine(128, 256, 1000, 64, 0.5) == [Level(64, 128, 500), Level(128, 256, 1000)]
    assert coarse_to_fine(512, 256, 1000, 64, 0.25) == [Level(64, 128, 250), Level(128, 256, 500),
                                                        Level(256, 256, 750), Level(512, 256, 1000)]
    assert coarse_to_fine(100, 64, 10, 40, 0.5) == [Level(50, 64, 5), Level(100, 64, 10)]  # not below 40


def test_a_short_schedule_passes_over_its_empty_levels_to_the_final_grid():
    levels = coarse_to_fine(64, 16, 2, 8, 0.5)
    assert [level.end for level in levels] == [0, 1, 1, 2], "the 8 and 32 px levels get no iteration"

    def make_level(level, vertices0, start):
        laplacian = mesh_laplacian("cotangent", rest_positions(level.resolution), grid_faces(level.resolution))
        return Optimisation(vertices0, level.resolution, pull_up, OptimConfig(iterations=2, lr=0.01),
                            RenderConfig(resolution=level.render_resolution, views=1), laplacian, start=start,
                            end=level.end)

    run = Schedule(levels, make_level, rest_positions(8))
    run.run()
    assert run.iteration == 2 and run.level == 3 and run.vdm().shape == (64, 64, 3)
    assert run.vdm()[..., 2].max() > 0  # it moved
