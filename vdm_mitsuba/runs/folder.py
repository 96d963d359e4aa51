"""Running an optimisation as a job: its run folder, snapshots, checkpoints, stop requests.

A run with an ``out`` writes OUT.exr and its resolved config OUT.toml, each atomically. While
it runs it can write snapshots (OUT_snapshots/iter_NNNNNN.exr and .png) and keeps a checkpoint
(OUT.checkpoint.npz, or the one given) at each snapshot and whenever it stops early: Ctrl-C,
SIGTERM or a stop file OUT.stop (``RunFolder.request_stop``: any process, on any system) finish
the current iteration, save the checkpoint and raise ``Interrupted``; resuming continues from
it to the same result as an uninterrupted run. A recorded run (vdm_mitsuba.jobs.recorded: every
run with an ``out``, whichever door started it) keeps OUT.status.json (``Status``) as it goes,
and a batch's or the studio's a preview OUT.png; ``RunFolder`` names them all.
"""
import contextlib
import dataclasses
import json
import os
import signal
import socket
import threading
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from ..brush import Brush
from ..config import RunConfig
from ..errors import InputError, Interrupted, WriteFailed
from ..exchange.atomic import atomic_path, check_output_path
from ..exchange.images import write_exr, write_png
from ..grid import grid_faces, vdm_to_vertices
from ..initial import initial_vdm, load_mask
from ..naming import config_path
from ..vdm import resample
from ..wording import Words, bare
from .hold import hold

# callback(iteration, loss, brush so far) -> False to stop the run (its checkpoint saved)
Callback = Callable[[int, float, Brush], object]


# A recorded run's states (its status file): waiting, going, stopped (with its checkpoint, if
# one was written: it can be resumed), finished (EXR, TOML and preview written), failed.
QUEUED, RUNNING, INTERRUPTED, DONE, FAILED = "queued", "running", "interrupted", "done", "failed"
STATES = (QUEUED, RUNNING, INTERRUPTED, DONE, FAILED)
ENDED = (INTERRUPTED, DONE, FAILED)


# What a run folder's files are called beside OUT.exr (the Blender add-on reads them through built.json).
STATUS_SUFFIX, STOP_SUFFIX, CHECKPOINT_SUFFIX = ".status.json", ".stop", ".checkpoint.npz"


class Status(NamedTuple):
    """What OUT.status.json says of a recorded run: one of STATES, the iteration reached of
    ``total``, the process and host running it, a line for people (why it stopped, how close a
    fit came), the last loss, the latest snapshot (its EXR and the PNG of its views) and the
    checkpoint while one is kept (absolute paths: a client reads them from its own folder), and
    when it failed the reason (``InputError.fields``, or ``message`` alone for a crash)."""

    state: str
    iteration: int
    total: int
    pid: int
    host: str
    message: str = ""
    loss: float | None = None
    snapshot: str | None = None
    snapshot_views: str | None = None
    checkpoint: str | None = None
    reason: dict | None = None


@dataclass(frozen=True)
class RunFolder:
    """Where a run writes, and the name of each thing it writes: OUT.exr (or nothing), its
    config OUT.toml, checkpoint, snapshots, and for a recorded run its status and preview.

    checkpoint: defaults to OUT.checkpoint.npz; without either, a stop keeps no checkpoint.
    snapshot_every: iterations between snapshots (written only with ``vdm``) and checkpoints.
    """

    vdm: Path | None = None
    half: bool = False
    snapshot_every: int = 0  # iterations; 0 for none
    checkpoint_path: Path | None = None
    resume: bool = False

    def __post_init__(self):
        if self.vdm is not None:
            out = check_output_path(self.vdm)
            if out.suffix.lower() != ".exr":
                raise InputError.bad_value("out", str(out), "a file name ending in .exr")
            object.__setattr__(self, "vdm", out)
        if self.checkpoint_path is not None:
            object.__setattr__(self, "checkpoint_path", check_output_path(self.checkpoint_path))
        if not (isinstance(self.snapshot_every, int) and self.snapshot_every >= 0):
            raise InputError.bad_value("snapshot_every", self.snapshot_every, "0 (none) or a positive count")
        if self.resume and self.checkpoint is None:
            raise InputError(Words(bare("resume"), ": expected a checkpoint to resume from (give out= or "
                                   "checkpoint=)"))

    @property
    def config(self) -> Path | None:
        return None if self.vdm is None else config_path(self.vdm)

    @property
    def checkpoint(self) -> Path | None:
        if self.checkpoint_path is not None:
            return self.checkpoint_path
        return None if self.vdm is None else self.vdm.with_suffix(CHECKPOINT_SUFFIX)

    @property
    def snapshots(self) -> Path | None:
        return None if self.vdm is None else self.vdm.with_name(self.vdm.stem + "_snapshots")

    @property
    def preview(self) -> Path | None:
        return None if self.vdm is None else self.vdm.with_suffix(".png")

    @property
    def status_path(self) -> Path | None:
        return None if self.vdm is None else self.vdm.with_suffix(STATUS_SUFFIX)

    @property
    def stop_path(self) -> Path | None:
        return None if self.vdm is None else self.vdm.with_suffix(STOP_SUFFIX)

    def hold(self):
        """Holds this folder for the block (vdm_mitsuba.runs.hold): a second run into it is refused.
        Its brush, snapshots, checkpoint and status are written only under it."""
        held = self.vdm if self.vdm is not None else self.checkpoint
        return contextlib.nullcontext() if held is None else hold(held)

    def request_stop(self) -> None:
        """Asks the run of this folder, in whatever process, to stop after its iteration (checkpoint saved)."""
        self.stop_path.touch()

    def stop_requested(self) -> bool:
        return self.stop_path is not None and self.stop_path.exists()

    def clear_stop(self) -> None:
        """Takes back a stop request (the run that honoured it, or ended, does)."""
        if self.stop_path is not None:
            self.stop_path.unlink(missing_ok=True)

    def snapshot_files(self) -> list[Path]:
        """The snapshot EXRs written so far, oldest first."""
        folder = self.snapshots
        return sorted(folder.glob("iter_*.exr")) if folder is not None and folder.is_dir() else []

    def latest_snapshot(self) -> dict:
        """The newest snapshot as a status names it: its EXR and the PNG of its views (absolute
        paths, None where there is none)."""
        found = self.snapshot_files()
        views = found[-1].with_suffix(".png") if found else None
        return {"snapshot": str(found[-1].absolute()) if found else None,
                "snapshot_views": str(views.absolute()) if views is not None and views.is_file() else None}

    def kept_checkpoint(self) -> str | None:
        """The checkpoint as a status names it: its absolute path while there is one."""
        return str(self.checkpoint.absolute()) if self.checkpoint is not None and self.checkpoint.is_file() else None

    def finished(self) -> bool:
        """Whether the brush, its TOML and its preview are all written (a finished recorded run)."""
        return self.vdm is not None and all(path.is_file() for path in (self.vdm, self.config, self.preview))

    def write_status(self, state: str, iteration: int, total: int, message: str = "", **fields) -> Status:
        """Writes OUT.status.json atomically (a status, not an output: rewritten as the run goes);
        ``fields``: Status's others (loss, snapshot, ...)."""
        if state not in STATES:
            raise ValueError(f"state {state!r}: expected one of {', '.join(STATES)}")
        status = Status(state, iteration, total, os.getpid(), socket.gethostname(), message, **fields)
        self.put_status(status)
        return status

    def put_status(self, status: Status | None) -> None:
        """Writes ``status`` as it is, atomically; None removes the status file."""
        if status is None:
            self.status_path.unlink(missing_ok=True)
            return
        with atomic_path(self.status_path) as tmp:
            tmp.write_text(json.dumps(status._asdict()))

    def status(self) -> Status | None:
        """The run's last written status, or None before it has one; one that cannot be read is
        bad input (``damaged``): it is left as it is."""
        if self.status_path is None or not self.status_path.is_file():
            return None
        try:
            return Status(**json.loads(self.status_path.read_text()))
        except (OSError, TypeError, ValueError) as err:
            raise damaged(self.status_path, "status file", err,
                          Words("delete it to run into ", bare("out"), " again")) from None


def damaged(path: Path, kind: str, err: Exception, remedy: Words) -> InputError:
    """A run folder's file that cannot be read (cut short by a full disk or a copy that stopped, or
    corrupt), as bad input: the file, what is wrong, and ``remedy``; the file stays for the user."""
    return InputError(Words(f"{path}: a damaged {kind} ({type(err).__name__}: {err}); ", remedy,
                            f" (the {kind} is left as it is)"), value=str(path))


def build_optimisation(config: RunConfig, loss_term):
    """The optimisation of ``config`` under ``loss_term``: one level, or coarse to fine with
    ``optim.coarse_resolution``. Each level has the Laplacian of the initial shape at its own
    resolution, and ``loss_term`` is wrapped by the regularised baseline when
    ``optim.laplacian_reg`` > 0. A vdm_mitsuba.loop.Schedule (torch and the renderer are
    imported here, so a run folder's names and checks cost no torch)."""
    from ..laplacian import mesh_laplacian
    from ..loop import Optimisation, Schedule, coarse_to_fine

    grid, optim = config.grid, config.optim

    def initial_vertices(resolution: int) -> np.ndarray:
        return vdm_to_vertices(initial_vdm(grid.init, resolution, grid.init_axes))

    def make_level(level, vertices0: np.ndarray, start: int) -> Optimisation:
        rest = initial_vertices(level.resolution)
        laplacian = mesh_laplacian(optim.laplacian, rest, grid_faces(level.resolution))
        term = loss_term
        if optim.laplacian_reg > 0:  # the regularised baseline (paper's comparisons), off by default
            from ..regularize import LaplacianRegularization

            term = LaplacianRegularization(loss_term, laplacian, rest, optim.laplacian_reg)
        mask = load_mask(grid.mask, level.resolution) if grid.mask else None
        render = dataclasses.replace(config.render, resolution=level.render_resolution)
        return Optimisation(vertices0, level.resolution, term, optim, render, laplacian, mask, grid.mask_ratio,
                            start, level.end)

    levels = coarse_to_fine(grid.resolution, config.render.resolution, optim.iterations, optim.coarse_resolution,
                            optim.final_share)
    return Schedule(levels, make_level, initial_vertices(levels[0].resolution))


@contextlib.contextmanager
def torch_threads(threads: int):
    """Runs the block with torch's intra-op thread count at ``threads``, then restores it. The
    count shapes a CPU brush (its sums split differently: 1 and 2 threads differ by about 3e-5
    radii after 30 tiny-model iterations, scripts/bench_threads.py), so a run records it and a
    run of its TOML or checkpoint uses it again."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def run_threads(folder: RunFolder, threads: int | None = None) -> int:
    """The thread count of a run: a resumed run's checkpoint's, else ``threads`` (what the TOML
    it is made from recorded), else torch's now."""
    import torch

    if folder.resume and folder.checkpoint is not None and folder.checkpoint.is_file():
        saved = read_checkpoint(folder.checkpoint)
        if "threads" in saved:
            return int(saved["threads"])
    return threads or torch.get_num_threads()


def save_checkpoint(path: Path, run, config: RunConfig, threads: int) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, config=np.array(config.to_toml()), threads=np.array(threads), **run.state_dict())


def read_checkpoint(path: Path) -> dict:
    """The arrays of checkpoint ``path`` (its config a TOML string); a cut or corrupt one is bad input."""
    if not path.is_file():
        raise InputError(Words(bare("resume"), f": no checkpoint at {path}"))
    try:
        with np.load(path) as saved:
            return {key: saved[key] for key in saved.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:  # numpy's and zipfile's words for it
        raise damaged_checkpoint(path, err) from None


def damaged_checkpoint(path: Path, err: Exception) -> InputError:
    return damaged(path, "checkpoint", err, Words("run without ", bare("resume"), " to start again"))


def load_checkpoint(path: Path, run, config: RunConfig) -> None:
    state = read_checkpoint(path)
    state.pop("threads", None)  # read by run_threads
    try:
        saved = RunConfig.from_dict(tomllib.loads(str(state.pop("config"))), str(path))
    except (KeyError, tomllib.TOMLDecodeError) as err:
        raise damaged_checkpoint(path, err) from None
    if saved.to_dict() != config.to_dict():
        diffs = [f"{name} {old!r} -> {new!r}" for name, old, new in config.differences(saved)]
        raise InputError(Words(bare("resume"), f": checkpoint {path} was made with a different config: "
                               f"{'; '.join(diffs)}"))
    try:
        run.load_state_dict(state)
    except (KeyError, ValueError) as err:
        raise damaged_checkpoint(path, err) from None


def write_snapshot(folder: Path, run) -> None:
    name = f"iter_{run.iteration:06d}"
    write_exr(folder / f"{name}.exr", run.vdm())
    if run.last_normals is not None:  # the views of the last iteration, side by side
        write_png(folder / f"{name}.png", np.concatenate(list(run.last_normals.numpy()), axis=1))


@contextlib.contextmanager
def stop_requests():
    """Turns the first Ctrl-C or SIGTERM into a request checked between iterations; a second
    Ctrl-C interrupts at once. Signals reach only the main thread: elsewhere (a web server's
    worker) it requests nothing, and runs stop through their callback or their stop file."""
    requested = []
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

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


def run_job(config: RunConfig, loss_term, outputs: RunFolder, callback: Callback | None = None) -> Brush:
    """Runs the optimisation with snapshots, checkpoints and ``callback``, writes the outputs and
    returns the brush, all under the folder's hold (``RunFolder.hold``). A stop (signal, stop file,
    or ``callback`` returning False) saves the checkpoint and raises ``Interrupted`` carrying the
    brush so far. Torch's thread count the run is under (``torch_threads``) is recorded in its
    checkpoints and ``brush.info['threads']``."""
    with outputs.hold():
        return _run_held(config, loss_term, outputs, callback)


def _run_held(config: RunConfig, loss_term, outputs: RunFolder, callback: Callback | None) -> Brush:
    import torch

    threads = torch.get_num_threads()
    run = build_optimisation(config, loss_term)
    if outputs.resume:
        load_checkpoint(outputs.checkpoint, run, config)

    def brush_so_far() -> Brush:  # at the final resolution, also while a coarser level runs
        return Brush(resample(run.vdm(), config.grid.resolution), config,
                     info={"iteration": run.iteration, "skipped_steps": len(run.skipped), "threads": threads})

    def stop():
        if outputs.checkpoint is not None:
            save_checkpoint(outputs.checkpoint, run, config, threads)
        outputs.clear_stop()  # honoured
        return Interrupted(run.iteration, outputs.checkpoint, brush_so_far())

    with stop_requests() as requested:
        def on_step(run, loss):
            if outputs.snapshot_every and run.iteration % outputs.snapshot_every == 0:
                if outputs.snapshots is not None:
                    write_snapshot(outputs.snapshots, run)
                if outputs.checkpoint is not None:
                    save_checkpoint(outputs.checkpoint, run, config, threads)
            wanted = True
            if callback is not None:
                wanted = callback(run.iteration, loss, brush_so_far())
            if (requested or wanted is False or outputs.stop_requested()) and run.iteration < config.optim.iterations:
                raise stop()

        try:
            run.run(on_step)
        except KeyboardInterrupt:  # a second Ctrl-C: the state still holds the last finished iteration
            raise stop() from None
        except (Interrupted, InputError):
            raise
        except Exception:
            if run.iteration > 0 and outputs.checkpoint is not None:
                with contextlib.suppress(WriteFailed):  # a full disk: the error raised on says so
                    save_checkpoint(outputs.checkpoint, run, config, threads)  # a crash loses no finished iteration
            raise
    brush = brush_so_far()
    if outputs.vdm is not None:
        brush.save(outputs.vdm, half=outputs.half)
    if outputs.checkpoint is not None:
        outputs.checkpoint.unlink(missing_ok=True)
    return brush
