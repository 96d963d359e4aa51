"""The loop's region mask: exact zeros outside while it holds, release, and resume across it."""
import numpy as np

from vdm_mitsuba.config import OptimConfig, RenderConfig
from vdm_mitsuba.grid import grid_faces, rest_positions
from vdm_mitsuba.loop import Optimisation
from vdm_mitsuba.sobolev import mesh_laplacian
from vdm_mitsuba.vdm import pixel_positions

RES = 16


def pull_up(step):
    """A loss that wants every vertex higher: it moves the whole free grid."""
    return -step.vertices[:, 2].sum() + 0 * step.normals.sum()


def square_mask():
    x, y = np.moveaxis(pixel_positions(RES), -1, 0)
    mask = ((np.abs(x) < 0.5) & (np.abs(y) < 0.5)).astype(np.float32)
    mask[(np.abs(x) < 0.6) & (np.abs(y) < 0.6) & (mask == 0)] = 0.5  # a grey rim
    return mask.ravel()


def run(iterations, mask_ratio, steps=None, state=None):
    laplacian = mesh_laplacian("cotangent", rest_positions(RES), grid_faces(RES))
    opt = Optimisation(rest_positions(RES), RES, pull_up, OptimConfig(iterations=iterations, lr=0.01),
                       RenderConfig(resolution=16, views=1), laplacian, square_mask(), mask_ratio)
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

