"""What a loss term sees at one iteration, and the loss-term protocol.

Loss terms (fit's matches, the text guidances, the regularised baseline) depend only on this
module, not on the loop that runs them.
"""
from dataclasses import dataclass, field
from typing import Callable, Protocol

import torch


@dataclass(kw_only=True)
class Step:
    """One iteration's inputs to a loss term.

    iteration  : the iteration's number, from 0; iterations: the run's total.
    vertices   : (V, 3) float32 grid positions in brush radii, +Z the normal; requires grad.
    cameras    : the iteration's cameras (vdm_mitsuba.render.Camera).
    generator  : a torch.Generator seeded for this iteration (reproducible noise, timesteps).
    render_seed: the sampler seed of the normals (to render a target alike).
    render     : ``render(vertices, cameras, seed) -> (N, R, R, 3)`` normal maps, differentiable.
    rendered   : the normal maps once rendered (by ``normals``), else None: terms that never
                 look at images cost no render.
    """

    iteration: int
    iterations: int
    vertices: torch.Tensor
    cameras: list = field(default_factory=list)
    generator: torch.Generator | None = None
    render_seed: int = 0
    render: Callable[[torch.Tensor, list, int], torch.Tensor] | None = None
    rendered: torch.Tensor | None = None

    @property
    def normals(self) -> torch.Tensor:
        """(N, R, R, 3) float32 normal maps (n + 1) / 2 over a 0.25 grey background, from ``cameras``."""
        if self.rendered is None:
            self.rendered = self.render(self.vertices, self.cameras, self.render_seed)
        return self.rendered

    @property
    def progress(self) -> float:
        """iteration / iterations, in [0, 1)."""
        return self.iteration / self.iterations


class LossTerm(Protocol):
    """A loss term maps one Step to a scalar torch loss whose gradient reaches the vertices."""

    def __call__(self, step: Step) -> torch.Tensor: ...
