"""Whole jobs behind the CLI: build the stages from a RunConfig, run, bake, write.

A run writes OUT.exr and its resolved config OUT.toml, each atomically. While it runs it can
write snapshots (OUT_snapshots/iter_NNNNNN.exr and .png) and keeps a checkpoint
(OUT.checkpoint.npz) at each snapshot and whenever it stops early: Ctrl-C or SIGTERM finish
the current iteration, save the checkpoint and exit; ``--resume`` continues from it to the same
result as an uninterrupted run.
"""
import contextlib
import signal
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import RunConfig
from .errors import InputError, Interrupted
from .files import atomic_path, check_output_path, write_exr, write_png
from .grid import grid_faces, vdm_to_vertices
from .initial import initial_vdm, load_mask
from .loop import Optimisation
from .meshes import symmetric_surface_distance


@dataclass(frozen=True)
class Outputs:
    """Where a run writes, and how: from OUT.exr the config, checkpoint and snapshot paths."""

    vdm: Path
    half: bool = False
    snapshot_every: int = 0  # iterations; 0 for none
    resume: bool = False
    progress: bool = True

    def __post_init__(self):
        out = check_output_path(self.vdm)
        if out.suffix.lower() != ".exr":
            raise InputError(f"--out {out}: expected a file name ending in .exr")
        if self.snapshot_every < 0:
            raise InputError(f"--snapshot-every {self.snapshot_every}: expected 0 (none) or a positive count")

    @property
    def config(self) -> Path:
        return self.vdm.with_suffix(".toml")

    @property
    def checkpoint(self) -> Path:
        return self.vdm.with_suffix(".checkpoint.npz")

    @property
    def snapshots(self) -> Path:
        return self.vdm.with_name(self.vdm.stem + "_snapshots")


def build_optimisation(config: RunConfig, loss_term) -> Optimisation:
    grid = config.grid
    vertices0 = vdm_to_vertices(initial_vdm(grid.init, grid.resolution))
    mask = load_mask(grid.mask, grid.resolution) if grid.mask else None
    run = Optimisation(vertices0, grid.resolution, loss_term, config.optim, config.render, mask, grid.mask_ratio)
    if config.optim.laplacian_reg > 0:  # the regularised baseline (paper's comparisons), off by default
        from .regularize import LaplacianRegularization

        run.loss_term = LaplacianRegularization(loss_term, run.laplacian, vertices0, config.optim.laplacian_reg)
    return run


def save_checkpoint(path: Path, run: Optimisation, config: RunConfig) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, config=np.array(config.to_toml()), **run.state_dict())


def load_checkpoint(path: Path, run: Optimisation, config: RunConfig) -> None:
    if not path.is_file():
        raise InputError(f"--resume: no checkpoint at {path}")
    with np.load(path) as saved:
        state = {key: saved[key] for key in saved.files}
    saved = RunConfig.from_dict(tomllib.loads(str(state.pop("config"))), str(path))
    if saved.to_dict() != config.to_dict():
        diffs = [f"{name} {old!r} -> {new!r}" for name, old, new in config.differences(saved)]
        raise InputError(f"--resume: checkpoint {path} was made with a different config: {'; '.join(diffs)}")
    run.load_state_dict(state)


def write_snapshot(folder: Path, run: Optimisation) -> None:
    folder.mkdir(exist_ok=True)
    name = f"iter_{run.iteration:06d}"
    write_exr(folder / f"{name}.exr", run.vdm())
    if run.last_normals is not None:  # the views of the last iteration, side by side
        write_png(folder / f"{name}.png", np.concatenate(list(run.last_normals.numpy()), axis=1))


@contextlib.contextmanager
def stop_requests():
    """Turns the first Ctrl-C or SIGTERM into a request checked between iterations; a second
    Ctrl-C interrupts at once."""
    requested = []

    def request(signum, frame):
        if requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        requested.append(signum)

    previous = {sig: signal.signal(sig, request) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield requested
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_and_write(config: RunConfig, loss_term, outputs: Outputs) -> Optimisation:
    """Runs the optimisation with snapshots and checkpoints, then writes OUT.exr and OUT.toml."""
    run = build_optimisation(config, loss_term)
    if outputs.resume:
        load_checkpoint(outputs.checkpoint, run, config)

    with stop_requests() as requested:
        def on_step(run, loss):
            if outputs.snapshot_every and run.iteration % outputs.snapshot_every == 0:
                write_snapshot(outputs.snapshots, run)
                save_checkpoint(outputs.checkpoint, run, config)
            if requested and run.iteration < config.optim.iterations:
                save_checkpoint(outputs.checkpoint, run, config)
                raise Interrupted(run.iteration, outputs.checkpoint)

        try:
            run.run(progress=outputs.progress, on_step=on_step)
        except KeyboardInterrupt:  # a second Ctrl-C: the state still holds the last finished iteration
            save_checkpoint(outputs.checkpoint, run, config)
            raise Interrupted(run.iteration, outputs.checkpoint) from None
        except (Interrupted, InputError):
            raise
        except Exception:
            if run.iteration > 0:
                save_checkpoint(outputs.checkpoint, run, config)  # a crash loses no finished iteration
            raise
    with atomic_path(outputs.config) as tmp:
        tmp.write_text(config.to_toml({"skipped_steps": len(run.skipped)}))
    write_exr(outputs.vdm, run.vdm(), half=outputs.half)
    outputs.checkpoint.unlink(missing_ok=True)
    return run


def fit_brush(config: RunConfig, outputs: Outputs) -> dict:
    """``fit``: recover a VDM from config.fit.target; returns the distance to the target."""
    from .fit import FitLoss, displaced_pixels, load_target

    check_device(config.render.device)
    target_vertices, target_faces, target_displaced = load_target(config.fit.target)
    loss = FitLoss((target_vertices, target_faces), config.fit, config.render, config.grid.resolution ** 2)
    run = run_and_write(config, loss, outputs)
    vdm = run.vdm()
    return symmetric_surface_distance((vdm_to_vertices(vdm), grid_faces(config.grid.resolution)),
                                      (target_vertices, target_faces), displaced_pixels(vdm), target_displaced)


def check_device(device: str) -> None:
    import torch

    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available here; use --device cpu")


def generate_brush(config: RunConfig, outputs: Outputs) -> Optimisation:
    """``generate``: a VDM brush from config.guidance's text prompt."""
    from .guidance import load_components, make_guidance, model_dtype

    check_device(config.render.device)
    g = config.guidance
    components = load_components(g.model, config.render.device, model_dtype(g.precision))
    loss = make_guidance(g.name, components, g.prompt, g.cfg_scale, g.use_template, g.negative_prompt)
    return run_and_write(config, loss, outputs)
