"""The host at rest under a sculpted detail, estimated from the surface around it (SPEC section 7).

A dab moves only the vertices within its radius r, so the surface from r to 1.7 r around the
region (the band) is the host at rest. Its heights over the brush plane are filled in under the
region (vdm_mitsuba.fitting.heights). The region's vertices are placed on that host by the
uniform harmonic map of their graph onto it, the ring of vertices at rest held where it lies: as
Tutte's embedding gives back a plane's rest positions, this gives back a curved host's, where the
map onto the flat plane (vdm_mitsuba.fitting.mapping) squeezes them towards the ring by the
host's slope (measured: 0.016 radii on a sphere of radius 2 r, a brush 0.004 radii off; over the
host 0.001). The graph knows the rest positions only while the tessellation is the one the dab
moved: a decimated or remeshed sculpt spreads its vertices by its own shape. How far it is from
that one shows where the rest positions are known, on the vertices lying on the host; the further,
the more each vertex is pulled towards its projection onto the host, and the more so the less it
stands above it (a detail's skirt rested about under where it lies now, by as far as a dab moved
it sideways), and the brush normal is weighed by area, not by how the vertices crowd. Decimated
to half, scripts/bench_pick.py's ear (512 px) and real Blender's cap and tube
(tests/integration/test_pick_blender.py, 128 px) come within 0.0010 / 0.0070, 0.0012 / 0.0077 and
0.0028 / 0.0112 radii (mean / max) of the dabbed VDM, where they were 0.0062 / 0.026, 0.0025 /
0.012 and 0.0033 / 0.025. A strong pull undoes a detail that leans (the tube's leaning bump:
0.0073 at 30 x this one), so the pull is weak, and the graph squeezes a leaning detail's top;
that squeeze is undone by the detail's lean fitted to the map (``unleaned``), the map pulled hard
towards the projection less that lean, as far as the graph is distrusted: a remeshed ear (told
by how evenly it is tessellated over its own surface) comes within 0.0014 / 0.0090, where it was
0.0042 / 0.017, and real Blender's Dynamic Topology dab of it 0.0013 / 0.0050.
The brush normal is stamp's area normal of that host, so the map, the fill and the normal are
solved in turn until the normal settles.
"""
from typing import Callable, NamedTuple

import numpy as np

from ..errors import InputError
from ..meshes import connected_pieces, face_normals, vertex_normals
from ..stamp import NORMAL_RADIUS_FACTOR, area_normal
from ..wording import Words, bare
from .bake import signed_areas
from .heights import GRID_COUNT, HeightFill, choose_quadric
from .mapping import uniform_laplacian, untangle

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
# The pull of a vertex towards its projection: s x PULL x its area (radii^2) / (t^2 + PULL_FLOOR^2),
# t its height above the host (radii); per area, so that it weighs as much against the graph's
# springs whatever the mesh's density. s, from 0 to 1, is how far the graph is from the tessellation
# the dab moved (``distrust``): by how far it misplaces the vertices known at rest (RMS, radii), 0 up
# to GRAPH_TRUSTED (the dab's own tessellations here: grids 1e-7, icospheres 0.003-0.007), 1 from
# GRAPH_DISTRUSTED (the ear decimated 0.02-0.026); or, as a remesh keeps the graph true where the
# host is flat (the ear remeshed: 0.0076), by how evenly the detail is tessellated over its own
# surface, 0 up to EVEN_TRUSTED (the ear on the dab's icosphere 0.03, decimated 0.14), 1 from
# EVEN_DISTRUSTED (remeshed, 0.78). Its normal is then weighed by area too.
PULL, PULL_FLOOR = 0.02, 1e-3
GRAPH_TRUSTED, GRAPH_DISTRUSTED = 0.008, 0.016
EVEN_TRUSTED, EVEN_DISTRUSTED = 0.2, 0.6
# The pull towards the projection less the detail's lean (``unleaned``): s x LEAN_PULL x its area,
# whatever its height, so that a trusted graph (s = 0) keeps its own map.
LEAN_PULL = 300.0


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
    ring held and each inner vertex pulled towards a place of its own: the places p (N, 2)
    minimising the sum over edges of |P(p_i) - P(p_j)|^2 plus the sum of a_i |p_i - q_i|^2, P(p) =
    (p, h(p)), by Gauss-Newton (P linearised at each vertex, P(p + d) = P(p) + J d, J = [I; grad h]),
    from the map onto the flat plane. Each step solves (I2 x (L + A) + G^T L G) d = -(L P_xy + G L P_z
    + A (p - q)) over the inner vertices (L the uniform Laplacian's inner block, A the pulls, G the
    slopes) by conjugate gradients, preconditioned by the factor of L + A, which is made once."""

    def __init__(self, edges: np.ndarray, ring: np.ndarray, pull: np.ndarray, toward: np.ndarray):
        """edges : (E, 2) the region's polygon edges.  ring : (N,) bool the vertices held.
        pull : (N,) a_i, how hard each vertex is pulled towards ``toward`` (N, 2), its q_i."""
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        self.ring, self.inner = ring, ~ring
        self.pull, self.toward = pull[self.inner], toward[self.inner]
        self.laplacian = uniform_laplacian(edges, len(ring))
        rows = self.laplacian[self.inner]
        self.inner_laplacian = rows[:, self.inner].tocsc()
        self.held = rows[:, ring]
        pulled = (self.inner_laplacian + sp.diags(self.pull)).tocsc()
        self.factor = splu(pulled) if self.inner.any() else None  # None: every vertex held

    def flat(self, ring_plane: np.ndarray) -> np.ndarray:
        """(N, 2) the map onto the plane itself, the ring at ``ring_plane`` (K, 2): each inner vertex
        at the mean of its neighbours and its own place, weighted, (L_ii + A) p_i = -L_ib p_b + A q_i."""
        plane = np.zeros((len(self.ring), 2))
        plane[self.ring] = ring_plane
        if self.factor is not None:
            plane[self.inner] = self.factor.solve(self.pull[:, None] * self.toward - self.held @ ring_plane)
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
            return (laplacian @ d + self.pull[:, None] * d
                    + slope * (laplacian @ (slope * d).sum(axis=1))[:, None]).ravel()

        def preconditioner(r):
            return self.factor.solve(r.reshape(count, 2)).ravel()

        full = self.laplacian @ np.concatenate([plane, height[:, None]], axis=1)
        right = -(full[self.inner, :2] + slope * full[self.inner, 2:]
                  + self.pull[:, None] * (plane[self.inner] - self.toward))
        shape = (2 * count, 2 * count)
        step, _ = cg(LinearOperator(shape, normal), right.ravel(), rtol=1e-8, atol=0.0,
                     M=LinearOperator(shape, preconditioner))
        return step.reshape(count, 2)


def vertex_areas(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N,) a third of the area of each vertex's triangles (``faces`` (F, 3) over ``positions`` (N, 3))."""
    area = 0.5 * np.linalg.norm(face_normals(positions, faces), axis=1)
    return np.bincount(faces.ravel(), np.repeat(area / 3, 3), minlength=len(positions))


def resting(lift: np.ndarray, ring: np.ndarray, edges: np.ndarray, within: float) -> np.ndarray:
    """(N,) bool the region's vertices at rest: the ring, and those ``within`` of the host (``lift``
    (N,) their heights above it) joined to the ring through such vertices."""
    near = ring | (np.abs(lift) < within)
    pieces = connected_pieces(len(lift), edges, near)
    return near & np.isin(pieces, pieces[ring])


def distrust(local: np.ndarray, faces: np.ndarray, edges: np.ndarray, fill: HeightFill, ring: np.ndarray,
             held: np.ndarray) -> float:
    """s, 0 to 1: how far the region's graph is from the tessellation the dab moved, the larger of
    two signs (each ramped from its TRUSTED to its DISTRUSTED value):

    - the RMS radii by which the graph's map onto the host, the ring held and nothing pulled,
      misplaces the vertices ``held`` inside it, whose places are known (they lie on the host);
    - how evenly the detail is tessellated over its own surface. A dab stretches the triangles it
      moves, which at rest were as dense as those around them that stay, so at rest the detail
      holds as many triangles per area as its surroundings; a remesh spreads them evenly over
      the detail's surface, S times as many (S: its area over its area at rest). The sign is
      log(density ratio) / log S; the detail's area at rest is the region's (the graph's flat map
      onto the plane covers it) less that of the triangles held. A detail that hardly stretches
      (S < 1.1) gives 0: there every map places it alike."""
    def ramp(value, low, high):
        return float(np.clip((value - low) / (high - low), 0.0, 1.0))

    known = held & ~ring
    if not known.any():
        return 0.0
    count = len(ring)
    alone = RegionMap(edges, ring, np.zeros(count), np.zeros((count, 2)))
    flat = alone.flat(local[ring, :2])
    plane, _ = alone.onto(flat, local[ring, 2], fill)
    misplaced = float(np.sqrt(((plane[known] - local[known, :2]) ** 2).sum(axis=1).mean()))
    graph = ramp(misplaced, GRAPH_TRUSTED, GRAPH_DISTRUSTED)
    kept = held[faces].all(axis=1)
    if kept.all() or not kept.any() or (~kept).sum() < 10:  # no detail, or nothing around it to compare
        return graph
    around = np.abs(signed_areas(local[faces[kept], :2])).sum()
    hole = abs(signed_areas(flat[faces]).sum()) - around
    stretch = 0.5 * np.linalg.norm(face_normals(local, faces[~kept]), axis=1).sum() / max(hole, 1e-30)
    density = ((~kept).sum() / max(hole, 1e-30)) / (kept.sum() / max(around, 1e-30))
    evened = 0.0 if stretch < 1.1 else np.log(max(density, 1.0)) / np.log(stretch)
    return max(graph, ramp(evened, EVEN_TRUSTED, EVEN_DISTRUSTED))


def unleaned(plane: np.ndarray, local: np.ndarray, edges: np.ndarray, held: np.ndarray, lift: np.ndarray,
             pull: np.ndarray, area: np.ndarray, fill: HeightFill) -> tuple:
    """The places (N, 2) and heights (N,) of a re-tessellated region mapped again from the graph's
    map ``plane`` (N, 2), pulled by ``pull`` (N,) towards the sculpt's projection moved back by the
    detail's lean: the sideways offset of the graph's places from the projection, fitted as
    c1 t + c2 t^2 of the height t above the host (``lift``) over the vertices not ``held``, by area.
    The graph alone squeezes a leaning detail's top against the ring (the remeshed ear: a triangle
    stretched 12 x, 6.7 unleaned); the lean keeps what the graph says of the detail as a whole."""
    free = ~held
    powers = np.stack([lift, lift ** 2], axis=1)
    weight = np.sqrt(area[free])[:, None]
    lean, *_ = np.linalg.lstsq(weight * powers[free], weight * (plane[free] - local[free, :2]), rcond=None)
    return RegionMap(edges, held, pull, local[:, :2] + powers @ lean).onto(plane, local[held, 2], fill)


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
    frame's. A triangle the map folds is unfolded (vdm_mitsuba.fitting.mapping.untangle).
    """
    normal = band_normals.sum(axis=0)
    normal /= np.linalg.norm(normal)
    known = band[band_samples(band, band_ring, band_normals, normal)]
    area = vertex_areas(positions, faces)
    quadric, rest, trust = None, None, None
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
        lift = local[:, 2] - fill.at(local[:, :2])
        held = resting(lift, ring, edges, within)
        if trust is None:
            trust = distrust(local, faces, edges, fill, ring, held)
        pull = trust * PULL * area / (lift ** 2 + PULL_FLOOR ** 2)
        region_map = RegionMap(edges, held, pull, local[:, :2])
        start = region_map.flat(local[held, :2]) if rest is None else rest @ frame[:2].T  # the last frame's, turned
        start[held] = local[held, :2]
        plane, height = region_map.onto(start, local[held, 2], fill)
        if trust > 0 and (~held).sum() > 10:
            plane, height = unleaned(plane, local, edges, held, lift, pull + trust * LEAN_PULL * area, area, fill)
        lying = held & ~ring  # where they lie on the plane, but the host's height under them: the VDM's 0 is the host
        height[lying] = fill.at(plane[lying])
        rest = np.concatenate([plane, height[:, None]], axis=1) @ frame  # back in the file's axes
        rest[ring] = positions[ring]
        # stamp's normal sums vertex normals, so it leans towards where vertices crowd: as the dab's
        # tessellation did where the graph is trusted, as an even one would where it is not
        even = vertex_areas(rest, faces)
        weights = (1 - trust) + trust * even / even.mean()
        settled = area_normal(rest, vertex_normals(rest, faces) * weights[:, None], np.zeros(3), 1.0)
        if settled is None:
            raise InputError(Words(bare("radius"), f": no vertex of the host within {NORMAL_RADIUS_FACTOR:g} x the "
                                   "radius of the centre to take the brush normal from; expected a larger radius"))
        if np.linalg.norm(settled - normal) < SETTLED:
            break
        normal = settled
    # Gauss-Newton, the pulls and the vertices held inside are outside Tutte's theorem: where they
    # fold a triangle (a re-tessellated sculpt can), the fold's patch is re-placed by Tutte's map
    untangled = untangle(plane, faces, edges, ring)
    moved = np.flatnonzero((untangled != plane).any(axis=1))
    if moved.size:
        plane, height = untangled, height.copy()
        height[moved] = fill.at(plane[moved])
    return Host(frame, plane, height)
