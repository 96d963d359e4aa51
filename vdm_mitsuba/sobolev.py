"""Sobolev preconditioning (Nicolet et al. 2021, "Large Steps in Inverse Rendering of Geometry").

The optimiser works on u = (I + lambda L) v instead of the vertex positions v. A gradient
g = dLoss/dv becomes dLoss/du = (I + lambda L)^-1 g, which diffuses it smoothly over the mesh.
The outer ring of the grid is pinned (Dirichlet): those vertices keep their positions, so the
baked VDM border stays exactly zero, and the system is solved for the free vertices only:
    (I + lambda L)_FF v_F = u_F - (lambda L)_FP v_P.
"""
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy import fft

from .grid import border_mask


def edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) unique undirected edges of triangles ``faces`` (F, 3), smaller index first."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    return np.unique(np.sort(e, axis=1), axis=0)


def _laplacian_from_weights(i, j, w, n) -> sp.csr_matrix:
    adjacency = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    adjacency = adjacency.tocsr()
    return (sp.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency).tocsr()


def combinatorial_laplacian(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """(n, n) L = D - A with unit weight per edge: L_ii = degree, L_ij = -1 for neighbours."""
    e = edges(faces)
    return _laplacian_from_weights(e[:, 0], e[:, 1], np.ones(len(e)), n)


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """(n, n) cotangent Laplacian: edge (i, j) weighs (cot a + cot b) / 2 over its opposite angles."""
    v = np.asarray(vertices, np.float64)
    f = faces.astype(np.int64)
    i, j, w = [], [], []
    for k in range(3):
        a, b, c = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]  # angle at a, opposite edge (b, c)
        ab, ac = v[b] - v[a], v[c] - v[a]
        cross = np.linalg.norm(np.cross(ab, ac), axis=1)
        cot = np.einsum("ij,ij->i", ab, ac) / np.maximum(cross, 1e-12)
        i.append(b), j.append(c), w.append(cot / 2)
    return _laplacian_from_weights(np.concatenate(i), np.concatenate(j), np.concatenate(w), len(v))


def mesh_laplacian(name: str, vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """The (V, V) Laplacian ``name`` ('cotangent' or 'combinatorial') of a mesh (its initial shape)."""
    if name == "cotangent":
        return cotangent_laplacian(vertices, faces)
    return combinatorial_laplacian(faces, len(vertices))


def grid_nested_dissection(resolution: int) -> np.ndarray:
    """(R*R,) elimination order of the grid's vertices by nested dissection: halves, then separator.

    Rows or columns of the grid split it into independent halves, which keeps the Cholesky-like
    factor nearly as sparse as possible (George 1973); SuperLU then uses it as given.
    """
    order = []

    def dissect(block):
        h, w = block.shape
        if h * w <= 16:
            order.append(block.ravel())
        elif h >= w:
            dissect(block[: h // 2]), dissect(block[h // 2 + 1:]), order.append(block[h // 2])
        else:
            dissect(block[:, : w // 2]), dissect(block[:, w // 2 + 1:]), order.append(block[:, w // 2])

    dissect(np.arange(resolution * resolution).reshape(resolution, resolution))
    return np.concatenate(order)


class SobolevSolver:
    """(I + lambda L) restricted to the free vertices: the maps between positions and u.

    laplacian : (n, n) sparse Laplacian of the initial mesh.
    pinned    : (n,) bool, vertices held where they are.
    order     : optional (n,) order of the unknowns; ``free`` lists the free vertices in it.
    Subclasses provide ``solve``.
    """

    def __init__(self, laplacian: sp.spmatrix, lam: float, pinned: np.ndarray, order: np.ndarray | None = None):
        n = laplacian.shape[0]
        self.lam = float(lam)
        self.free = np.flatnonzero(~pinned)
        self.pinned = np.flatnonzero(pinned)
        if order is not None:
            is_free = np.zeros(n, bool)
            is_free[self.free] = True
            self.free = order[is_free[order]]
        system = (sp.identity(n, format="csr") + self.lam * laplacian).tocsr()
        self.coupling = system[self.free][:, self.pinned]
        self.free_block = system[self.free][:, self.free].tocsc()

    def solve(self, b: np.ndarray) -> np.ndarray:
        """(I + lambda L)_FF^-1 b for b (F, 3), free vertices in ``self.free`` order."""
        raise NotImplementedError

    def to_differential(self, v: np.ndarray) -> np.ndarray:
        """u_F = (I + lambda L)_F. v for all positions v (n, 3) -> (F, 3)."""
        return (self.free_block @ v[self.free] + self.coupling @ v[self.pinned]).astype(np.float32)

    def from_differential(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Positions (n, 3): ``v`` with its free rows replaced by the solve of u_F; pinned rows kept."""
        out = np.array(v, np.float32)
        out[self.free] = self.solve(u - self.coupling @ v[self.pinned])
        return out


class FactorisedSolver(SobolevSolver):
    """Any mesh and pinned set: factorised once (SuperLU, float32), solved every iteration.

    order : optional (n,) elimination order (e.g. grid_nested_dissection); default MMD.
    """

    def __init__(self, laplacian: sp.spmatrix, lam: float, pinned: np.ndarray, order: np.ndarray | None = None):
        super().__init__(laplacian, lam, pinned, order)
        self.lu = spla.splu(self.free_block.astype(np.float32), permc_spec="NATURAL" if order is not None else "MMD_AT_PLUS_A",
                            diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._pool = ThreadPoolExecutor(2) if (os.cpu_count() or 1) > 1 else None

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, np.float32)
        if self._pool is None or b.ndim == 1 or b.shape[1] < 2:
            return self.lu.solve(b)
        # SuperLU releases the GIL: the x and y columns on one core, z on the other.
        parts = self._pool.map(lambda cols: self.lu.solve(np.ascontiguousarray(b[:, cols])), [slice(0, 2), slice(2, None)])
        return np.concatenate(list(parts), axis=1)


class SpectralSolver(SobolevSolver):
    """The flat grid with its border pinned, exactly: (I + lambda L)_FF is then the 5-point stencil
    1 + 4 lambda, -lambda on the (R-2)^2 interior, which the 2-D sine transform (DST-I) diagonalises,
    so a solve is two transforms and a division; no factorisation. Free vertices in row-major order.
    """

    def __init__(self, laplacian: sp.spmatrix, lam: float, resolution: int):
        super().__init__(laplacian, lam, border_mask(resolution))
        m = resolution - 2
        stencil = 2 - 2 * np.cos(np.pi * np.arange(1, m + 1) / (m + 1))  # eigenvalues of tridiag(-1, 2, -1)
        self.shape = (m, m)
        self.eigenvalues = (1 + self.lam * (stencil[:, None] + stencil[None, :])).astype(np.float32)

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, np.float32)
        channels = np.ascontiguousarray(b.reshape(*self.shape, -1).transpose(2, 0, 1))
        workers = os.cpu_count() or 1
        c = fft.dstn(channels, type=1, axes=(1, 2), workers=workers, overwrite_x=True)
        c /= self.eigenvalues
        x = fft.idstn(c, type=1, axes=(1, 2), workers=workers, overwrite_x=True)
        return np.ascontiguousarray(x.transpose(1, 2, 0)).reshape(b.shape)


def is_flat_grid_system(laplacian: sp.spmatrix, resolution: int, pinned: np.ndarray) -> bool:
    """Whether ``laplacian`` on the grid's interior is the 5-point stencil and exactly the border
    is pinned: the cotangent Laplacian of the flat grid (zero initial VDM, no region mask)."""
    if not np.array_equal(pinned, border_mask(resolution)):
        return False
    m = resolution - 2
    second_difference = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    five_point = sp.kron(second_difference, sp.identity(m)) + sp.kron(sp.identity(m), second_difference)
    interior = np.flatnonzero(~pinned)
    deviation = abs(laplacian.tocsr()[interior][:, interior] - five_point)
    return deviation.nnz == 0 or deviation.max() <= 1e-6


def sobolev_solver(laplacian: sp.spmatrix, lam: float, pinned: np.ndarray, resolution: int) -> SobolevSolver:
    """The fastest exact solver of the grid's (I + lambda L): spectral where the system is the flat
    grid's, else SuperLU in nested-dissection order. (lambda = 0, the identity, is factorised.)"""
    if lam > 0 and is_flat_grid_system(laplacian, resolution, pinned):
        return SpectralSolver(laplacian, lam, resolution)
    return FactorisedSolver(laplacian, lam, pinned, grid_nested_dissection(resolution))
