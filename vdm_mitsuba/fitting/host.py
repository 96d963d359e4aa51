"""The host at rest under a sculpted detail, estimated from the surface around it (SPEC section 7).

A dab moves only the vertices within its radius r, so the surface from r to 1.7 r around the
region (the band) is the host at rest. Its heights over the brush plane are filled in under the
region (vdm_mitsuba.fitting.heights). The region's vertices are placed on that host by the
uniform harmonic map of their graph onto it, the ring of vertices at rest held where it lies: as
Tutte's embedding gives back a plane's rest positions, this gives back a curved host's, where the
map onto the flat plane (vdm_mitsuba.fitting.mapping) squeezes them towards the ring by the
host's slope (measured: 0.016 radii on a sphere of radius 2 r, a brush 0.004 radii off; over the
host 0.001). The brush normal is stamp's area normal of that host, so the map, the fill and the
normal are solved in turn until the normal settles.
"""
from typing import Callable, NamedTuple

import numpy as np

from ..errors import InputError
from ..stamp import NORMAL_RADIUS_FACTOR, area_normal, vertex_normals
from ..wording import Words, bare
from .bake import UVError, signed_areas
from .heights import GRID_COUNT, HeightFill, choose_quadric
from .mapping import uniform_laplacian

BAND = 1.7  # radii: the band of surface the fill continues reaches this far from the centre
SAMPLES = 400  # band vertices the fill passes through at most: all of the ring, the rest by index stride
# A band vertex whose normal turns further than 60 degrees from the brush normal is left out of
# the fill: where the host curves away, heights over the plane stop being a function.
FACING = 0.5
ITERATIONS = 6  # of map, fill and normal, at most
SETTLED = 1e-5  # radians: the normal has settled when it moves less (the brush turns 1e-5 x its height)
MAP_STEPS = 10  # Gauss-Newton steps of the map onto the host, at most
MAP_SETTLED = 1e-5  # radii: the map has settled when no vertex moves further
# radii: a region vertex this close to the host, joined to the ring through such vertices, is at
# rest and stays where it lies, the map placing only the others. Tight, because a vertex held
# loses any sideways move it made: a sheared bump's skirt moves 0.6 x as far sideways as up.
RESTING = 1e-5


class Host(NamedTuple):
    """The host at rest over a region, in the brush frame.

    frame  : (3, 3) rows brush X, Y and the normal n, in the file's axes.
    plane  : (N, 2) float64 each region vertex's place on the brush plane (radii from the centre).
    height : (N,) float64 the host's height there above the brush plane (radii).
    """

    frame: np.ndarray
    plane: np.ndarray
    height: np.ndarray


def band_samples(band: np.ndarray, ring: np.ndarray, normals: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Indices into ``band`` (M, 3) of the points the fill passes through, SAMPLES at most: of
    the ring (``ring`` (M,) bool) a quarter of them at most, the rest of the band facing ``normal``
    (``normals`` (M, 3) within 60 degrees of it), each by index stride, so the same vertices are
    taken whatever the sculpt's place, scale or turn. (The ring's own heights are the host's
    there; a dense ring taken whole would leave the band out.)"""
    def every(indices: np.ndarray, count: int) -> np.ndarray:
        return indices[::max(1, -(-len(indices) // max(count, 1)))]

    rim = every(np.flatnonzero(ring), SAMPLES // 4)
    return np.union1d(rim, every(np.flatnonzero(~ring & (normals @ normal >= FACING)), SAMPLES - len(rim)))


class RegionMap:
    """The uniform harmonic map of a region's graph onto a height field h over the brush plane, its
    ring held: the places p (N, 2) minimising the sum over edges of |P(p_i) - P(p_j)|^2, P(p) =
    (p, h(p)), by Gauss-Newton (P linearised at each vertex, P(p + d) = P(p) + J d, J = [I; grad h]),
    from the map onto the flat plane. Each step solves (I2 x L + G^T L G) d = -(L P_xy + G L P_z)
    over the inner vertices (L the uniform Laplacian's inner block, G the slopes) by conjugate
    gradients, preconditioned by L's factor, which is made once."""

    def __init__(self, edges: np.ndarray, ring: np.ndarray):
        """edges : (E, 2) the region's polygon edges.  ring : (N,) bool the vertices held."""
        from scipy.sparse.linalg import splu

        self.ring, self.inner = ring, ~ring
        self.laplacian = uniform_laplacian(edges, len(ring))
        rows = self.laplacian[self.inner]
        self.inner_laplacian = rows[:, self.inner].tocsc()
        self.held = rows[:, ring]
        self.factor = splu(self.inner_laplacian) if self.inner.any() else None  # None: every vertex held

    def flat(self, ring_plane: np.ndarray) -> np.ndarray:
        """(N, 2) the map onto the plane itself, the ring at ``ring_plane`` (K, 2): each inner vertex
        at the mean of its neighbours, L_ii p_i = -L_ib p_b."""
        plane = np.zeros((len(self.ring), 2))
        plane[self.ring] = ring_plane
        if self.factor is not None:
            plane[self.inner] = self.factor.solve(-(self.held @ ring_plane))
        return plane

    def onto(self, plane: np.ndarray, ring_height: np.ndarray, fill: HeightFill) -> tuple[np.ndarray, np.ndarray]:
        """The places (N, 2) and heights (N,) of the map onto ``fill``'s heights (read from its grid,
        HeightFill.sampled, when that has fewer points than the region; exactly at the places found),
        from ``plane`` (N, 2) (its ring where
        it is held), the ring's heights ``ring_height`` (K,)."""
        sampled = fill.sampled() if self.inner.sum() > GRID_COUNT ** 2 else fill  # a grid when it is fewer points
        plane, height = plane.copy(), np.zeros(len(self.ring))
        height[self.ring] = ring_height
        for _ in range(MAP_STEPS if self.factor is not None else 0):
            height[self.inner], slope = sampled.at(plane[self.inner], gradient=True)
            step = self._step(plane, height, slope)
            plane[self.inner] += step
            if np.abs(step).max() < MAP_SETTLED:
                break
        height[self.inner] = fill.at(plane[self.inner])
        return plane, height

    def _step(self, plane: np.ndarray, height: np.ndarray, slope: np.ndarray) -> np.ndarray:
        """(I, 2) the Gauss-Newton step of the inner vertices, their slopes ``slope`` (I, 2)."""
        from scipy.sparse.linalg import LinearOperator, cg

        count = len(slope)
        laplacian = self.inner_laplacian

        def normal(d):
            d = d.reshape(count, 2)
            return (laplacian @ d + slope * (laplacian @ (slope * d).sum(axis=1))[:, None]).ravel()

        def preconditioner(r):
            return self.factor.solve(r.reshape(count, 2)).ravel()

        full = self.laplacian @ np.concatenate([plane, height[:, None]], axis=1)
        right = -(full[self.inner, :2] + slope * full[self.inner, 2:])
        shape = (2 * count, 2 * count)
        step, _ = cg(LinearOperator(shape, normal), right.ravel(), rtol=1e-8, atol=0.0,
                     M=LinearOperator(shape, preconditioner))
        return step.reshape(count, 2)


def resting(local: np.ndarray, fill: HeightFill, ring: np.ndarray, edges: np.ndarray, within: float) -> np.ndarray:
    """(N,) bool the region's vertices at rest: the ring, and those ``within`` of the host's
    heights (``local`` (N, 3) in the brush frame) joined to the ring through such vertices."""
    from ..meshes import connected_pieces

    near = ring | (np.abs(local[:, 2] - fill.at(local[:, :2])) < within)
    pieces = connected_pieces(len(local), edges, near)
    return near & np.isin(pieces, pieces[ring])


def estimate_host(positions: np.ndarray, faces: np.ndarray, edges: np.ndarray, ring: np.ndarray, band: np.ndarray,
                  band_ring: np.ndarray, band_normals: np.ndarray,
                  frame_of: Callable[[np.ndarray], np.ndarray]) -> Host:
    """The host at rest under a region, in the frame ``frame_of(n)`` of its own area normal n
    (stamp.area_normal: the vertices within half the radius).

    positions : (N, 3) the region's vertices (radii from the centre, the file's axes); faces (F, 3)
                and polygon edges (E, 2) over them; ring (N,) bool: the vertices at rest around it.
    band      : (M, 3) the surface at rest around the region, ``band_ring`` (M,) bool which of it
                is the ring, ``band_normals`` (M, 3) its vertex normals.
    The vertices that lie on the host (``resting``) stay where they are; the others are mapped
    onto it (RegionMap). Starts from the band's mean normal and fills again until the normal
    settles; the band's points the fill goes through, and whether over a quadric, are the first
    frame's. Raises UVError when the map folds a triangle (the ring's projection bends back).
    """
    normal = band_normals.sum(axis=0)
    normal /= np.linalg.norm(normal)
    known = band[band_samples(band, band_ring, band_normals, normal)]
    quadric, rest = None, None
    for _ in range(ITERATIONS):
        frame = frame_of(normal)
        local, heights = positions @ frame.T, known @ frame.T
        if quadric is None:
            quadric = choose_quadric(heights[:, :2], heights[:, 2])
        fill = HeightFill.through(heights[:, :2], heights[:, 2], quadric)
        # as close as the band itself lies to the fill (a re-tessellated host strays from its own
        # fill by what the new tessellation cut off), and no closer than RESTING
        facing = band[band_normals @ normal >= FACING] @ frame.T
        within = max(RESTING, 2 * float(np.quantile(np.abs(facing[:, 2] - fill.at(facing[:, :2])), 0.99)))
        held = resting(local, fill, ring, edges, within)
        region_map = RegionMap(edges, held)
        start = region_map.flat(local[held, :2]) if rest is None else rest @ frame[:2].T  # the last frame's, turned
        start[held] = local[held, :2]
        plane, height = region_map.onto(start, local[held, 2], fill)
        lying = held & ~ring  # where they lie on the plane, but the host's height under them: the VDM's 0 is the host
        height[lying] = fill.at(plane[lying])
        rest = np.concatenate([plane, height[:, None]], axis=1) @ frame  # back in the file's axes
        rest[ring] = positions[ring]
        settled = area_normal(rest, vertex_normals(rest, faces), np.zeros(3), 1.0)
        if settled is None:
            raise InputError(Words(bare("radius"), f": no vertex of the host within {NORMAL_RADIUS_FACTOR:g} x the "
                                   "radius of the centre to take the brush normal from; expected a larger radius"))
        if np.linalg.norm(settled - normal) < SETTLED:
            break
        normal = settled
    flipped = int((signed_areas(plane[faces]) <= 0).sum())
    if flipped:
        raise UVError(f"the map onto the host folds {flipped} of {len(faces)} triangles")
    return Host(frame, plane, height)
