"""Heights over the brush plane filled in from scattered ones around a hole: the host at rest
under a sculpted detail, from the band of surface around it (vdm_mitsuba.fitting.host).

The fill continues the band smoothly (C1): a thin-plate spline through its heights with a
degree-4 polynomial beside the kernel (Duchon 1977; the polynomial keeps a sphere's quartic
term), over the quadric surface closest to the band. A polynomial follows a surface that curves
away from the plane badly (its heights steepen like a square root): on a cylinder of radius 1.2
brush radii the spline alone leaves 0.01 radii behind, over the cylinder itself nothing, and a
sphere, a cylinder or an ellipsoid is what a limb or a head is close to. Where the band is far
from any quadric the quadric can bend away in the hole, so it is kept only when it continues
the band better (``choose_quadric``).
"""
from typing import NamedTuple

import numpy as np

DEGREE = 4  # of the polynomial beside the thin-plate kernel
HELD_OUT = 1.25  # radii: the band's inner part, on which the fills solved from the rest are compared
# The grid a map reads the fill from: over the region's plane with a margin (radii), 97 samples a
# side (0.025 radii apart: cubic convolution is then within 1e-5 radii of a host's curvature).
GRID_EXTENT, GRID_COUNT = 1.2, 97


def monomials(points: np.ndarray, degree: int = DEGREE, derivative: int | None = None) -> np.ndarray:
    """(M, K) x^i y^j at points (M, 2) for every i + j <= degree (K = 15 for degree 4), or their
    derivatives along x (``derivative`` 0) or y (1)."""
    x, y = points[:, 0:1], points[:, 1:2]
    powers = [(total - j, j) for total in range(degree + 1) for j in range(total + 1)]
    if derivative is None:
        return np.concatenate([x ** i * y ** j for i, j in powers], axis=1)
    if derivative == 0:
        return np.concatenate([i * x ** max(i - 1, 0) * y ** j for i, j in powers], axis=1)
    return np.concatenate([j * x ** i * y ** max(j - 1, 0) for i, j in powers], axis=1)


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) |a_i - b_j|^2 of points a (A, 2) and b (B, 2), as |a|^2 + |b|^2 - 2 a.b (no (A, B, 2) array)."""
    return np.maximum((a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2 * a @ b.T, 0.0)


def thin_plate_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) phi(r) = r^2 log r between points a (A, 2) and b (B, 2), 0 where they meet."""
    r2 = squared_distances(a, b)
    return 0.5 * r2 * np.log(np.where(r2 > 0, r2, 1.0))


def thin_plate(points: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The thin-plate spline through ``values`` (M,) at ``points`` (M, 2) with a degree-4
    polynomial beside it, f(p) = sum_i w_i phi(|p - p_i|) + sum_k a_k m_k(p):
    [[Phi, P], [P^T, 0]] [w; a] = [values; 0]. Returns (w (M,), a (K,))."""
    basis = monomials(points)
    count, terms = basis.shape
    system = np.zeros((count + terms, count + terms))
    system[:count, :count] = thin_plate_kernel(points, points)
    system[:count, count:] = basis
    system[count:, :count] = basis.T
    solution = np.linalg.solve(system, np.concatenate([values, np.zeros(terms)]))
    return solution[:count], solution[count:]


def quadric_terms(points: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """(N, 9) the quadric's terms z^2, z x, z y, x^2, x y, y^2, x, y, 1 at points (N, 2), heights (N,)."""
    x, y, z = points[:, 0], points[:, 1], heights
    return np.stack([z * z, z * x, z * y, x * x, x * y, y * y, x, y, np.ones_like(x)], axis=1)


def quadric_heights(coefficients: np.ndarray, points: np.ndarray, gradient: bool = False):
    """(N,) the heights z over points (N, 2) of the quadric a z^2 + z (1 + c x + d y) + q(x, y) = 0,
    q = e x^2 + f x y + g y^2 + h x + i y + j (``coefficients`` (9,) a, c, ..., j): the root nearest
    the plane, in the form that stays exact as a -> 0 (a plane, a paraboloid). With ``gradient``,
    also (N, 2) dz/dx, dz/dy = -(dQ/dx, dQ/dy) / (dQ/dz)."""
    a, c, d, e, f, g, h, i, j = coefficients
    x, y = points[:, 0], points[:, 1]
    linear = 1 + c * x + d * y
    constant = e * x * x + f * x * y + g * y * y + h * x + i * y + j
    z = -2 * constant / (linear + np.sqrt(np.maximum(linear * linear - 4 * a * constant, 0)))
    if not gradient:
        return z
    slope = 2 * a * z + linear
    return z, -np.stack([c * z + 2 * e * x + f * y + h, d * z + f * x + 2 * g * y + i], axis=1) / slope[:, None]


def fit_quadric(points: np.ndarray, heights: np.ndarray, steps: int = 30) -> np.ndarray:
    """(9,) the quadric (``quadric_heights``) closest in height to ``heights`` (N,) over ``points``
    (N, 2): Gauss-Newton on the height residuals (dz/dtheta = -terms / (dQ/dz)) from the quadric
    and from the sphere a (x^2 + y^2 + z^2) + h x + i y + z + j = 0 that fit them best
    algebraically (linear; exact on a quadric), the closer of the two."""
    x, y, z = points[:, 0], points[:, 1], heights
    algebraic = np.linalg.lstsq(quadric_terms(points, z), -z, rcond=None)[0]
    sphere = np.linalg.lstsq(np.stack([x * x + y * y + z * z, x, y, np.ones_like(x)], axis=1), -z, rcond=None)[0]
    fits = [_gauss_newton(start, points, heights, steps)
            for start in (algebraic, np.array([sphere[0], 0, 0, sphere[0], 0, sphere[0], *sphere[1:]]))]
    return min(fits, key=lambda fit: fit[1])[0]


def _gauss_newton(coefficients: np.ndarray, points: np.ndarray, heights: np.ndarray, steps: int) -> tuple:
    """(coefficients, cost): ``fit_quadric``'s descent from ``coefficients``."""
    x, y = points[:, 0], points[:, 1]
    cost = float(((heights - quadric_heights(coefficients, points)) ** 2).sum())
    for _ in range(steps):
        fitted = quadric_heights(coefficients, points)
        slope = 2 * coefficients[0] * fitted + 1 + coefficients[1] * x + coefficients[2] * y  # dQ/dz
        step = np.linalg.lstsq(-quadric_terms(points, fitted) / slope[:, None], heights - fitted, rcond=None)[0]
        for scale in 0.5 ** np.arange(12):  # the longest step that lowers the cost
            trial = coefficients + scale * step
            trial_cost = float(((heights - quadric_heights(trial, points)) ** 2).sum())
            if trial_cost < cost:
                break
        else:
            break
        coefficients, settled, cost = trial, cost - trial_cost <= 1e-12 * cost, trial_cost
        if settled:
            break
    return coefficients, cost


class HeightFill(NamedTuple):
    """Heights over the brush plane: a quadric (or None) plus a thin-plate spline through what
    it leaves at the band's ``points`` (M, 2)."""

    quadric: np.ndarray | None
    points: np.ndarray
    spline: tuple

    @classmethod
    def through(cls, points: np.ndarray, heights: np.ndarray, quadric: bool) -> "HeightFill":
        """The fill through ``heights`` (M,) at ``points`` (M, 2), over the closest quadric or not."""
        surface = fit_quadric(points, heights) if quadric else None
        left = heights if surface is None else heights - quadric_heights(surface, points)
        return cls(surface, points, thin_plate(points, left))

    def at(self, points: np.ndarray, gradient: bool = False):
        """(N,) the heights at points (N, 2); with ``gradient``, also their (N, 2) gradient."""
        return self.plus_quadric(points, gradient, self.spline_at(points, gradient))

    def spline_at(self, points: np.ndarray, gradient: bool = False, chunk: int = 4096):
        """The spline's part of ``at``, ``chunk`` points at a time. Its gradient in p is
        sum_i w_i (p - p_i)(log |p - p_i|^2 + 1) plus the polynomial's."""
        weights, polynomial = self.spline
        heights, slopes = np.zeros(len(points)), np.zeros((len(points), 2))
        for k in range(0, len(points), chunk):
            part = points[k:k + chunk]
            r2 = squared_distances(part, self.points)
            log = np.log(np.where(r2 > 0, r2, 1.0))
            heights[k:k + chunk] = (0.5 * r2 * log) @ weights + monomials(part) @ polynomial
            if gradient:
                log += 1.0
                log[r2 == 0] = 0.0  # the kernel is flat at its centre
                polynomial_slopes = np.stack([monomials(part, derivative=axis) @ polynomial for axis in (0, 1)], 1)
                slopes[k:k + chunk] = (part * (log @ weights)[:, None] - log @ (weights[:, None] * self.points)
                                       + polynomial_slopes)
        return (heights, slopes) if gradient else heights

    def plus_quadric(self, points: np.ndarray, gradient: bool, spline):
        if self.quadric is None:
            return spline
        surface = quadric_heights(self.quadric, points, gradient)
        return (spline[0] + surface[0], spline[1] + surface[1]) if gradient else spline + surface

    def sampled(self, extent: float = GRID_EXTENT, count: int = GRID_COUNT) -> "SampledHeights":
        """The fill with its spline sampled on a grid over [-extent, extent]^2, for the many
        evaluations of a map (the quadric, cheap, stays exact)."""
        axis = np.linspace(-extent, extent, count)
        x, y = np.meshgrid(axis, axis, indexing="ij")
        values = self.spline_at(np.stack([x.ravel(), y.ravel()], axis=1)).reshape(count, count)
        return SampledHeights(self, values, extent)


class SampledHeights(NamedTuple):
    """A fill whose spline is read from a (C, C) grid over [-extent, extent]^2 (``values[i, j]``
    at x_i, y_j) by cubic convolution (Keys 1981, a = -1/2: C1, exact on quadratics)."""

    fill: HeightFill
    values: np.ndarray
    extent: float

    def at(self, points: np.ndarray, gradient: bool = False):
        """(N,) the heights at points (N, 2) and, with ``gradient``, their (N, 2) gradient; a point
        past the grid reads its edge cell's cubic."""
        count = len(self.values)
        spacing = 2 * self.extent / (count - 1)
        cell = (points + self.extent) / spacing
        corner = np.clip(np.floor(cell).astype(np.int64), 1, count - 3)
        t = cell - corner  # (N, 2)
        weights = _keys_weights(t)  # (N, 2, 4) along x and y
        ix = corner[:, 0:1] + np.arange(-1, 3)  # (N, 4)
        iy = corner[:, 1:2] + np.arange(-1, 3)
        patch = self.values[ix[:, :, None], iy[:, None, :]]  # (N, 4, 4)
        spline = np.einsum("na,nab,nb->n", weights[:, 0], patch, weights[:, 1])
        if gradient:
            slopes = _keys_slopes(t)
            spline = spline, np.stack([np.einsum("na,nab,nb->n", slopes[:, 0], patch, weights[:, 1]),
                                       np.einsum("na,nab,nb->n", weights[:, 0], patch, slopes[:, 1])], 1) / spacing
        return self.fill.plus_quadric(points, gradient, spline)


def _keys_weights(t: np.ndarray) -> np.ndarray:
    """(..., 4) Keys' cubic convolution weights of the samples at -1, 0, 1, 2 for offsets t in [0, 1)."""
    t2, t3 = t * t, t * t * t
    return np.stack([-t3 + 2 * t2 - t, 3 * t3 - 5 * t2 + 2, -3 * t3 + 4 * t2 + t, t3 - t2], axis=-1) / 2


def _keys_slopes(t: np.ndarray) -> np.ndarray:
    """(..., 4) the weights' derivatives in t."""
    t2 = t * t
    return np.stack([-3 * t2 + 4 * t - 1, 9 * t2 - 10 * t, -9 * t2 + 8 * t + 1, 3 * t2 - 2 * t], axis=-1) / 2


def choose_quadric(points: np.ndarray, heights: np.ndarray) -> bool:
    """Whether the fill through the band's ``heights`` (M,) at ``points`` (M, 2) should go over the
    closest quadric: solved from the band beyond HELD_OUT radii, it must land closer (worst
    height) on the band's inner part than the spline alone does."""
    inner = np.sqrt((points ** 2).sum(axis=1)) < HELD_OUT
    if inner.all() or not inner.any() or (~inner).sum() < 30:
        return False
    errors = [np.abs(HeightFill.through(points[~inner], heights[~inner], quadric).at(points[inner])
                     - heights[inner]).max() for quadric in (False, True)]
    return bool(errors[1] < errors[0])
