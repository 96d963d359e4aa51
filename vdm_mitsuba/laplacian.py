"""Mesh Laplacians L = D - W of the grid's initial shape, as in large-steps' ``geometry.py``.

Both are scaled as the Large Steps package (and Text2VDM's copy of it) builds them, so that
lambda means the same smoothing here as there:

    cotangent      W_ij = cot a_ij + cot b_ij   (the two angles opposite edge (i, j))
    combinatorial  W_ij = 1 for each edge       (L_ii = the vertex's degree)
"""
import numpy as np
import scipy.sparse as sp


def edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) unique undirected edges of triangles ``faces`` (F, 3), smaller index first."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    return np.unique(np.sort(e, axis=1), axis=0)


def _laplacian_from_weights(i, j, w, n) -> sp.csr_matrix:
    """D - W for symmetric weights w on pairs (i, j) (repeated pairs add up)."""
    adjacency = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    adjacency = adjacency.tocsr()
    return (sp.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency).tocsr()


def combinatorial_laplacian(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """(n, n) L = D - A with unit weight per edge: L_ii = degree, L_ij = -1 for neighbours."""
    e = edges(faces)
    return _laplacian_from_weights(e[:, 0], e[:, 1], np.ones(len(e)), n)


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """(n, n) cotangent Laplacian: edge (i, j) weighs cot a + cot b over its opposite angles
    (large-steps' ``laplacian_cot``; twice the (cot a + cot b) / 2 of the discrete Laplace-Beltrami
    operator without its area weights)."""
    v = np.asarray(vertices, np.float64)
    f = faces.astype(np.int64)
    i, j, w = [], [], []
    for k in range(3):
        a, b, c = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]  # angle at a, opposite edge (b, c)
        ab, ac = v[b] - v[a], v[c] - v[a]
        cross = np.linalg.norm(np.cross(ab, ac), axis=1)
        cot = np.einsum("ij,ij->i", ab, ac) / np.maximum(cross, 1e-12)
        i.append(b), j.append(c), w.append(cot)
    return _laplacian_from_weights(np.concatenate(i), np.concatenate(j), np.concatenate(w), len(v))


def mesh_laplacian(name: str, vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """The (V, V) Laplacian ``name`` ('cotangent' or 'combinatorial') of a mesh (its initial shape)."""
    if name == "cotangent":
        return cotangent_laplacian(vertices, faces)
    return combinatorial_laplacian(faces, len(vertices))
