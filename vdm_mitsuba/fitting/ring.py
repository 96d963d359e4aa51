"""Whether a region's ring stays at rest, and the smallest radius at which it does.

A dab moves only the host's vertices within its radius (SPEC section 7), so a region picked at a
radius smaller than the dab's has a ring on the detail itself: no host is under it to take the
brush from. With the base the ring's vertices are seen to have moved. Without it, the band of
surface just outside the ring (vdm_mitsuba.fitting.host) tells: at rest, the fill solved from
its outer part (past HELD_OUT radii) continues to its inner part to within the tessellation's own
error (measured on scenes/ear.ply's ear dabbed by real Blender at radius 1 on an icosphere cap of
radius 3, 126,476 vertices, and on it decimated to half: 1e-6 to 4e-5 radii at and past the dab's
radius, 0.007 at 0.95 of it, 0.06 at 0.7 of it); over a detail it does not.
"""
from typing import Callable

import numpy as np

from .heights import HELD_OUT, HeightFill
from .host import FACING

CROSSED = 1e-3  # radii: the band's inner part this far off the fill of its outer part is not at rest
# radii: and no further off it where the ring folds, the host itself curves away (a tube of radius
# 0.6 R: 0.0035); a ring on a detail's flank stands far further off (0.5 to 0.9 R on the L, the
# ear and the lobe of tests/integration/test_harvest_blender.py's cap)
FOLDED = 0.02
MOVED = 1e-5  # radii: a ring vertex of the base moved this far by the sculpt is not at rest
GROWTH, LARGEST = 1.05, 8.0  # the search for the radius at rest: steps of 5 %, up to 8 x the radius given
SETTLED = 0.01  # and then halved until within 1 % of it
POINTS = 200  # of the band's outer part the fill goes through, by index stride (and 4 x as many of the inner part)


def every(indices: np.ndarray, count: int) -> np.ndarray:
    """``count`` of ``indices`` at most, by stride (the same ones whatever the mesh's place or turn)."""
    return indices[::max(1, -(-len(indices) // count))]


def tangent_frame(normal: np.ndarray) -> np.ndarray:
    """(3, 3) rows: two unit axes square to the unit ``normal`` (3,), and it (the band's own frame,
    whose turn about the normal does not matter to a fill)."""
    side = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    return np.stack([side, np.cross(normal, side), normal])


def band_misfit(band: np.ndarray, normals: np.ndarray) -> float:
    """Radii by which the band's inner part (within HELD_OUT of the centre) lies off the fill
    solved from its outer part, the closer of the fills over a quadric and without (0 where either
    part, or the band, is missing). band : (M, 3) radii from the centre; normals : (M, 3) its vertex normals;
    only the band facing its mean normal within 60 degrees counts (as the host's fill)."""
    normal = normals.sum(axis=0)
    if not np.linalg.norm(normal) > 0:  # no band (the region is all the surface): nothing to judge by
        return 0.0
    normal /= np.linalg.norm(normal)
    local = band @ tangent_frame(normal).T
    facing = normals @ normal >= FACING
    near = np.sqrt((band ** 2).sum(axis=1)) < HELD_OUT
    inner, outer = every(np.flatnonzero(facing & near), 4 * POINTS), every(np.flatnonzero(facing & ~near), POINTS)
    if len(outer) < 30 or not len(inner):
        return 0.0
    return min(float(np.abs(HeightFill.through(local[outer, :2], local[outer, 2], quadric).at(local[inner, :2])
                            - local[inner, 2]).max()) for quadric in (False, True))


def resting_scale(at_rest: Callable[[float], bool | None]) -> float | None:
    """The smallest scale s > 1 (the radius s x the one given) whose ring ``at_rest(s)`` says is at
    rest (True; None: the region reaches the mesh's border there, so no larger one is tried), to
    within SETTLED; None when there is none up to LARGEST."""
    low, high = 1.0, None
    scale = GROWTH
    while scale <= LARGEST:
        found = at_rest(scale)
        if found is None:
            return None
        if found:
            high = scale
            break
        low, scale = scale, scale * GROWTH
    if high is None:
        return None
    while high / low > 1 + SETTLED:
        middle = np.sqrt(low * high)
        if at_rest(middle):
            high = middle
        else:
            low = middle
    return high
