"""The Laplacians against dense loops (the cotangent one written from large-steps' formula, as
Text2VDM's release builds it), and the preconditioner's round trip and residual."""
import numpy as np
import pytest

from vdm_mitsuba.adam import AdamState, uniform_adam
from vdm_mitsuba.grid import border_mask, grid_faces, rest_positions
from vdm_mitsuba.laplacian import combinatorial_laplacian, cotangent_laplacian, mesh_laplacian
from vdm_mitsuba.sobolev import FactorisedSolver, SpectralSolver, grid_nested_dissection, sobolev_solver


def bumpy_grid(resolution, seed=0):
    v = rest_positions(resolution).astype(np.float64)
    v[:, 2] = np.random.default_rng(seed).uniform(0, 0.2, len(v))
    return v, grid_faces(resolution)


def dense_combinatorial(faces, n):
    L = np.zeros((n, n))
    for f in faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            L[a, b] = L[b, a] = -1
    np.fill_diagonal(L, 0)
    np.fill_diagonal(L, -L.sum(axis=1))
    return L


def release_cotangent(v, faces):
    """largesteps/geometry.py ``laplacian_cot`` step by step: side lengths A, B, C opposite each
    corner, Heron's area, cot = (B^2 + C^2 - A^2) / area / 4 placed at L[v1, v2] (and so on),
    L += L^T, then the column sums on the diagonal minus L."""
    W = np.zeros((len(v), len(v)))
    for v0, v1, v2 in faces:
        A = np.linalg.norm(v[v1] - v[v2])
        B = np.linalg.norm(v[v0] - v[v2])
        C = np.linalg.norm(v[v0] - v[v1])
        s = (A + B + C) / 2
        area = np.sqrt(max(s * (s - A) * (s - B) * (s - C), 1e-12))
        W[v1, v2] += (B * B + C * C - A * A) / area / 4
        W[v2, v0] += (A * A + C * C - B * B) / area / 4
        W[v0, v1] += (A * A + B * B - C * C) / area / 4
    W += W.T
    return np.diag(W.sum(axis=0)) - W


def test_combinatorial_laplacian_matches_dense_reference():
    v, f = bumpy_grid(5)
    np.testing.assert_allclose(combinatorial_laplacian(f, len(v)).toarray(), dense_combinatorial(f, len(v)))


def test_cotangent_laplacian_matches_dense_reference():
    v, f = bumpy_grid(5)
    np.testing.assert_allclose(cotangent_laplacian(v, f).toarray(), release_cotangent(v, f), atol=1e-9)


def test_cotangent_laplacian_of_flat_grid_is_twice_the_five_point_stencil():
    """Each grid edge faces two 45-degree angles (cot 1 + cot 1); the diagonals face right angles."""
    v, f = rest_positions(6), grid_faces(6)
    L = cotangent_laplacian(v, f).toarray()
    interior = 2 * 6 + 2
    assert L[interior, interior] == pytest.approx(8)
    assert sorted(np.round(L[interior][L[interior] != 0], 6)) == [-2, -2, -2, -2, 8]


def test_nested_dissection_is_a_permutation():
    order = grid_nested_dissection(37).order
    assert np.array_equal(np.sort(order), np.arange(37 * 37))


@pytest.mark.parametrize("laplacian", ["combinatorial", "cotangent"])
def test_round_trip_and_solve_residual(laplacian):
    resolution = 24
    v, f = bumpy_grid(resolution, seed=1)
    L = cotangent_laplacian(v, f) if laplacian == "cotangent" else combinatorial_laplacian(f, len(v))
    pinned = border_mask(resolution)
    solver = FactorisedSolver(L, 15.0, pinned, resolution)
    v = v.astype(np.float32)
    back = solver.from_differential(solver.to_differential(v), v * 0 + v * pinned[:, None])
    np.testing.assert_allclose(back, v, atol=2e-5)

    b = np.random.default_rng(2).normal(size=(len(solver.free), 3)).astype(np.float32)
    x = solver.solve(b)
    residual = np.abs(solver.free_block @ x - b).max() / np.abs(b).max()
    assert residual < 1e-5
    dense = np.eye(len(v)) + 15.0 * L.toarray()
    np.testing.assert_allclose(x, np.linalg.solve(dense[np.ix_(solver.free, solver.free)], b), atol=1e-4)


@pytest.mark.parametrize("columns, region", [(1, "blob"), (3, "blob"), (3, "middle row only free")])
def test_factorised_solve_with_a_pinned_region_matches_a_dense_solve(columns, region):
    """Pinning a mask's black region empties parts of the dissection tree, or whole levels of it
    (when only the top separator stays free); the level solve holds."""
    resolution = 21
    v, f = bumpy_grid(resolution, seed=5)
    L = cotangent_laplacian(v, f)
    yy, xx = np.mgrid[:resolution, :resolution]
    if region == "blob":
        pinned = border_mask(resolution) | ((yy - 6) ** 2 + (xx - 13) ** 2 < 20).ravel() | (xx == 4).ravel()
    else:
        pinned = border_mask(resolution) | (yy != resolution // 2).ravel()
    solver = FactorisedSolver(L, 15.0, pinned, resolution)
    assert sorted(solver.free) == list(np.flatnonzero(~pinned))
    b = np.random.default_rng(6).normal(size=(len(solver.free), columns)).astype(np.float32).squeeze()
    dense = (np.eye(len(v)) + 15.0 * L.toarray())[np.ix_(solver.free, solver.free)]
    x = solver.solve(b)
    assert x.shape == b.shape
    np.testing.assert_allclose(x, np.linalg.solve(dense, b), atol=1e-5 * np.abs(b).max())


@pytest.mark.parametrize("resolution", [8, 23])
def test_spectral_solve_equals_the_factorised_one_on_the_flat_grid(resolution):
    v, f = rest_positions(resolution), grid_faces(resolution)
    L = cotangent_laplacian(v, f)
    pinned = border_mask(resolution)
    spectral = sobolev_solver(L, 15.0, pinned, resolution)
    assert isinstance(spectral, SpectralSolver)
    factorised = FactorisedSolver(L, 15.0, pinned, resolution)
    b = np.zeros((len(v), 3), np.float32)
    b[~pinned] = np.random.default_rng(3).normal(size=(len(spectral.free), 3))
    x = spectral.solve(b[spectral.free])
    assert x.shape == (len(spectral.free), 3) and x.dtype == np.float32
    assert np.abs(spectral.free_block @ x - b[spectral.free]).max() / np.abs(b).max() < 1e-5
    by_vertex = np.zeros_like(b)
    by_vertex[factorised.free] = factorised.solve(b[factorised.free])
    np.testing.assert_allclose(x, by_vertex[spectral.free], atol=1e-5)

    displaced = v.copy()
    displaced[~pinned] += np.random.default_rng(4).normal(0, 0.05, (len(spectral.free), 3)).astype(np.float32)
    back = spectral.from_differential(spectral.to_differential(displaced), v)
    np.testing.assert_allclose(back, displaced, atol=1e-5)


def test_the_spectral_solver_is_chosen_only_for_the_flat_grid_with_its_border_pinned():
    r = 12
    flat, f = rest_positions(r), grid_faces(r)
    bumpy = bumpy_grid(r)[0]
    border = border_mask(r)
    masked = border.copy()
    masked[5 * r + 5] = True

    def chosen(laplacian, lam=15.0, pinned=border):
        return type(sobolev_solver(laplacian, lam, pinned, r))

    assert chosen(mesh_laplacian("cotangent", flat, f)) is SpectralSolver
    assert chosen(mesh_laplacian("cotangent", bumpy, f)) is FactorisedSolver
    assert chosen(mesh_laplacian("combinatorial", flat, f)) is FactorisedSolver, "its diagonal edges count"
    assert chosen(mesh_laplacian("cotangent", flat, f), pinned=masked) is FactorisedSolver
    assert chosen(mesh_laplacian("cotangent", flat, f), lam=0.0) is FactorisedSolver


def test_pinned_vertices_never_move():
    resolution = 12
    v, f = bumpy_grid(resolution)
    v = v.astype(np.float32)
    solver = FactorisedSolver(combinatorial_laplacian(f, len(v)), 15.0, border_mask(resolution), resolution)
    moved = solver.from_differential(solver.to_differential(v) + 1.0, v)
    assert np.array_equal(moved[border_mask(resolution)], v[border_mask(resolution)])
    assert np.abs(moved[~border_mask(resolution)] - v[~border_mask(resolution)]).min() > 0


def test_uniform_adam_first_step_is_lr_times_sign_scaled_by_max():
    start = AdamState.zeros((2, 3))
    g = np.array([[1.0, -2.0, 4.0], [0.0, 0.5, -4.0]], np.float32)
    step, state = uniform_adam(start, g, lr=0.1)
    # t = 1: m_hat = g, sqrt(v_hat) = |g|, so the step is lr * g / max|g|.
    np.testing.assert_allclose(step, 0.1 * g / 4.0, rtol=1e-5)
    assert state.t == 1 and start.t == 0 and not start.m.any(), "the old state is left as it was"
