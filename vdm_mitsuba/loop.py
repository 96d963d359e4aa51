"""The optimisation loop: render, score with a pluggable loss term, precondition, step."""
from typing import Callable, NamedTuple

import numpy as np
import scipy.sparse as sp
import torch

from .adam import AdamState, uniform_adam
from .config import OptimConfig, RenderConfig
from .errors import NonFiniteGradients
from .grid import border_mask, grid_faces, vdm_to_vertices, vertices_to_vdm
from .render import NormalRenderer, sample_cameras
from .sobolev import SobolevSolver, sobolev_solver
from .step import LossTerm, Step
from .vdm import resample, zero_border
from .wording import Words, hint

SKIP_WINDOW = 20  # iterations over which skipped (non-finite) steps are counted; most skipped stops the run


class Optimisation:
    """A running optimisation of the grid's vertex positions under one loss term.

    Each iteration: sample cameras, render normal maps, score them, take the gradient through
    the Sobolev solve, step uniform Adam on u, map back to positions (SPEC section 2).

    vertices0 : (R*R, 3) initial grid positions in brush radii.
    laplacian : (R*R, R*R) sparse Laplacian of the initial mesh (the preconditioner's L).
    mask      : (R*R,) in [0, 1], white = free, or None.
    start, end: the iterations it runs, [start, end) of the run's ``optim.iterations`` (one level
                of a coarse-to-fine ``Schedule``); by default all of them. Seeds, the learning
                rate's decay and the mask's share follow the run's iteration, not the level's.
    """

    def __init__(self, vertices0: np.ndarray, resolution: int, loss_term: LossTerm, optim: OptimConfig,
                 render: RenderConfig, laplacian: sp.spmatrix, mask: np.ndarray | None = None,
                 mask_ratio: float = 1.0, start: int = 0, end: int | None = None):
        self.resolution, self.loss_term, self.optim, self.render_config = resolution, loss_term, optim, render
        faces = grid_faces(resolution)
        self.renderer = NormalRenderer(faces, len(vertices0), render.resolution, render.views, render.fov,
                                       render.device,
                                       render.normal_space)
        self.laplacian = laplacian
        self.vertices0 = np.array(vertices0, np.float32)
        self.vertices = self.vertices0
        self.iteration, self.end = start, optim.iterations if end is None else end
        self.mask = None if mask is None else np.asarray(mask, np.float32).ravel()
        self.mask_until = 0 if mask is None else round(mask_ratio * optim.iterations)
        self.masked = self.mask_until > start
        self.solver = self._solver(self.masked)
        self.u_init = self.solver.to_differential(self.vertices)
        self.u = self.u_init.copy()
        self.adam = AdamState.zeros(self.u.shape)
        self.device = "cuda" if render.device == "cuda" else "cpu"
        self.skipped: list[int] = []  # iterations whose gradient was not finite (nothing changed)
        self.last_normals = None

    def _solver(self, masked: bool) -> SobolevSolver:
        """The preconditioner; while the mask holds, its black (0) region is pinned like the border,
        so unused VDM areas stay exactly zero (confining u alone lets the global solve move them)."""
        pinned = border_mask(self.resolution)
        if masked:
            pinned = pinned | (self.mask <= 0)
        return sobolev_solver(self.laplacian, self.optim.lam, pinned, self.resolution)

    def _release_mask(self) -> None:
        """Ends the mask's hold: a new preconditioner with the border pinned only; u and Adam carry over."""
        old_free, self.solver = self.solver.free, self._solver(False)
        slot = np.empty(len(self.vertices), np.int64)
        slot[self.solver.free] = np.arange(len(self.solver.free))

        def carry(moment):
            out = np.zeros((len(self.solver.free), 3), np.float32)
            out[slot[old_free]] = moment
            return out

        self.u = self.solver.to_differential(self.vertices)
        self.adam = AdamState(carry(self.adam.m), carry(self.adam.v), self.adam.t)
        self.masked = False

    def _seed(self, salt: int) -> int:
        return int(np.random.SeedSequence([self.optim.seed, self.iteration, salt]).generate_state(1)[0] >> 1)

    def step(self) -> float:
        """One iteration; returns its loss. The state changes only at the very end, at once."""
        opt = self.optim
        cameras = sample_cameras(np.random.default_rng(self._seed(0)), self.render_config.views,
                                 self.render_config.elevation, self.render_config.radius, self.render_config.fov)
        vertices = torch.from_numpy(self.vertices).to(self.device).requires_grad_(True)
        generator = torch.Generator().manual_seed(self._seed(2))
        step = Step(iteration=self.iteration, iterations=opt.iterations, vertices=vertices, cameras=cameras,
                    generator=generator, render_seed=self._seed(1), render=self.renderer.render)
        loss = self.loss_term(step)
        loss.backward()
        grad = vertices.grad.cpu().numpy() if vertices.grad is not None else np.zeros_like(self.vertices)
        normals = None if step.rendered is None else step.rendered.detach().cpu()
        if not np.isfinite(grad).all():  # an fp16/bf16 overflow: stepping would poison u and Adam for good
            self.last_normals = normals
            self._skip()
            return float(loss.detach())
        grad_u = self.solver.solve(grad[self.solver.free])
        if self.masked:  # d/du of u_init + (u - u_init) * mask: the clip sees the masked gradient
            grad_u *= self.mask[self.solver.free, None]
        norm = float(np.linalg.norm(grad_u))
        if norm > opt.grad_clip:
            grad_u *= opt.grad_clip / norm
        lr = opt.lr * opt.lr_decay ** (self.iteration // opt.lr_decay_every)
        update, adam = uniform_adam(self.adam, grad_u, lr)
        u = self.u - update
        vertices = self.solver.from_differential(self._confined(u), self.vertices)
        self.u, self.adam, self.vertices, self.last_normals = u, adam, vertices, normals
        self.iteration += 1
        if self._mask_ends():
            self._release_mask()
        return float(loss.detach())

    def _confined(self, u: np.ndarray) -> np.ndarray:
        """The u the positions follow: while the mask holds, u_init + (u - u_init) * mask, formed
        afresh from the unmasked u each iteration as the release does (so grey values scale the
        offset once, not once per step)."""
        if not self.masked:
            return u
        return self.u_init + (u - self.u_init) * self.mask[self.solver.free, None]

    def _skip(self) -> None:
        """Counts the iteration without changing u, Adam or the positions; stops the run when
        most of the last ``SKIP_WINDOW`` iterations were skipped."""
        self.skipped.append(self.iteration)
        self.iteration += 1
        if self._mask_ends():
            self._release_mask()
        recent = sum(1 for k in self.skipped if k >= self.iteration - SKIP_WINDOW)
        if recent > SKIP_WINDOW // 2:
            raise NonFiniteGradients(Words(f"{recent} of the last {SKIP_WINDOW} iterations had a non-finite (NaN or "
                                           f"Inf) gradient and were skipped, the last at iteration "
                                           f"{self.iteration - 1}; with ", hint("precision", "fp16"), " or ",
                                           hint("precision", "bf16"), ", use ", hint("precision", "fp32")))

    def _mask_ends(self) -> bool:
        """Whether the mask has held for its share of the run and iterations of this level remain without it."""
        return self.masked and self.mask_until <= self.iteration < self.end

    def run(self, on_step: Callable[["Optimisation", float], None] | None = None) -> None:
        """Steps until ``end``; ``on_step(self, loss)`` after each iteration
        (progress, snapshots, checkpoints, stop requests)."""
        while self.iteration < self.end:
            loss = self.step()
            if on_step is not None:
                on_step(self, loss)

    def vdm(self) -> np.ndarray:
        """(R, R, 3) the current displacements, border exactly zero (pinned)."""
        return zero_border(vertices_to_vdm(self.vertices, self.resolution))

    def state_dict(self) -> dict:
        """Everything a resumed run needs (seeds follow from the iteration). The positions follow
        from u too, but are kept as they are: a next level starts from them exactly."""
        return {"iteration": self.iteration, "u": self.u, "vertices": self.vertices,
                "adam_m": self.adam.m, "adam_v": self.adam.v,
                "adam_t": self.adam.t, "skipped": np.array(self.skipped, np.int64)}

    def load_state_dict(self, state: dict) -> None:
        self.iteration = int(state["iteration"])
        if self._mask_ends():
            self._release_mask()  # the saved u and moments belong to the released phase
        self.u = np.asarray(state["u"], np.float32)
        self.adam = AdamState(np.asarray(state["adam_m"], np.float32), np.asarray(state["adam_v"], np.float32),
                              int(state["adam_t"]))
        self.skipped = [int(k) for k in state.get("skipped", ())]
        self.vertices = np.asarray(state["vertices"], np.float32)


class Level(NamedTuple):
    """One level of a coarse-to-fine schedule: grid and render resolution, and the run's
    iteration at which it ends (it starts where the level before ended)."""

    resolution: int
    render_resolution: int
    end: int


def coarse_to_fine(resolution: int, render_resolution: int, iterations: int, coarse_resolution: int,
                   final_share: float) -> list[Level]:
    """The levels of a run: ``resolution`` halved as often as it stays at least
    ``coarse_resolution``, then doubled back level by level (a single level when
    ``coarse_resolution`` is 0 or above half of it). The final level takes ``final_share`` of
    the iterations and the coarser ones share the rest equally. A coarser level renders at
    twice its grid resolution, up to ``render_resolution``: finer renders than that see no
    more of its faces and cost more."""
    grids = [resolution]
    while coarse_resolution and grids[0] // 2 >= coarse_resolution:
        grids.insert(0, grids[0] // 2)
    if len(grids) == 1:
        return [Level(resolution, render_resolution, iterations)]
    coarse = iterations - round(final_share * iterations)
    ends = [round(coarse * (k + 1) / (len(grids) - 1)) for k in range(len(grids) - 1)] + [iterations]
    return [Level(r, min(render_resolution, 2 * r), end) for r, end in zip(grids[:-1], ends[:-1], strict=True)] + \
        [Level(resolution, render_resolution, iterations)]


# make_level(level, vertices0 (R*R, 3) of the level's grid, start iteration) -> its Optimisation
LevelFactory = Callable[[Level, np.ndarray, int], Optimisation]


class Schedule:
    """A run over coarse-to-fine levels, each an ``Optimisation`` of its own grid.

    A level starts from the positions the one before ended with, resampled to its grid (as a
    VDM, the way Blender reads one), with its own preconditioner and fresh Adam moments (the
    old ones belong to another grid). One level is the plain loop. The run's iteration counts
    on across levels, so its seeds are those of a one-level run at the same iteration.
    """

    def __init__(self, levels: list[Level], make_level: LevelFactory, vertices0: np.ndarray):
        self.levels, self.make_level = levels, make_level
        self.level = 0
        self.stage = make_level(levels[0], vertices0, 0)
        self.iterations = levels[-1].end

    def __getattr__(self, name):  # iteration, skipped, loss_term, last_normals, vdm(): the current level's
        if name == "stage":
            raise AttributeError(name)
        return getattr(self.stage, name)

    def step(self) -> float:
        """One iteration of the current level, moving on first past the levels that have ended
        (a short run's coarse levels may have no iterations at all)."""
        while self.stage.iteration >= self.stage.end and self.level + 1 < len(self.levels):
            finer = self.levels[self.level + 1].resolution
            self._enter(self.level + 1, vdm_to_vertices(resample(self.stage.vdm(), finer)))
        return self.stage.step()

    def _enter(self, level: int, vertices0: np.ndarray) -> None:
        skipped = self.stage.skipped
        self.stage = self.make_level(self.levels[level], vertices0, self.stage.iteration)
        self.stage.skipped, self.level = skipped, level

    def run(self, on_step: Callable[["Schedule", float], None] | None = None) -> None:
        """Steps until the last level's end; ``on_step(self, loss)`` after each iteration."""
        while self.iteration < self.iterations:
            loss = self.step()
            if on_step is not None:
                on_step(self, loss)

    def state_dict(self) -> dict:
        """The current level's state, its index and (past the first) the positions it started from."""
        state = {**self.stage.state_dict(), "level": self.level}
        if self.level:
            state["level_vertices0"] = self.stage.vertices0
        return state

    def load_state_dict(self, state: dict) -> None:
        level = int(state.get("level", 0))
        if level:
            self.stage.iteration = int(state["iteration"])
            self._enter(level, np.asarray(state["level_vertices0"], np.float32))
        self.stage.load_state_dict(state)
