"""Laplacian regularisation: the baseline the Sobolev preconditioner replaces (Nicolet et al. 2021).

Instead of stepping on u = (I + lambda L) v, the plain-gradient baseline (lambda = 0) adds a
smoothness penalty to the loss. It acts on the displacement from the initial grid, d = v - v0,
so the rest shape (a flat plane, a spike) costs nothing and only roughness added by the
optimisation is penalised:

    loss + weight * sum_i |(L d)_i|^2        (L: (V, V), d: (V, 3), brush radii)
"""
import numpy as np
import scipy.sparse as sp
import torch

from .step import LossTerm, Step


class LaplacianRegularization:
    """``term`` plus ``weight`` * sum over vertices of |L (v - v0)|^2.

    term : the loss term being regularised.  laplacian : (V, V) sparse.  vertices0 : (V, 3).
    """

    def __init__(self, term: LossTerm, laplacian: sp.spmatrix, vertices0: np.ndarray, weight: float):
        coo = laplacian.tocoo()
        self.laplacian = torch.sparse_coo_tensor(np.stack([coo.row, coo.col]), coo.data.astype(np.float32),
                                                 coo.shape, check_invariants=True).coalesce()
        self.term, self.weight = term, float(weight)
        self.vertices0 = torch.from_numpy(np.asarray(vertices0, np.float32))

    def penalty(self, vertices: torch.Tensor) -> torch.Tensor:
        """sum_i |(L (v - v0))_i|^2 for vertices (V, 3); differentiable."""
        if self.laplacian.device != vertices.device:  # moved once, not every iteration
            self.laplacian, self.vertices0 = self.laplacian.to(vertices.device), self.vertices0.to(vertices.device)
        smooth = torch.sparse.mm(self.laplacian, vertices - self.vertices0)
        return (smooth ** 2).sum()

    def __call__(self, step: Step) -> torch.Tensor:
        return self.term(step) + self.weight * self.penalty(step.vertices)
