"""Runs of the studio: one folder per run under OUT/runs, one worker that runs them in order.

runs/ID/ is a run folder (vdm_mitsuba.runs.folder.RunFolder) for ``--out runs/ID/brush.exr``: brush.exr,
brush.toml, brush_snapshots/, brush.checkpoint.npz, the preview brush.png and the status
brush.status.json (state, iteration, total), written by ``recorded_run`` as a batch writes its
brushes; beside them the request, run.json (command, title, output options), the run's config
as run.toml from the moment it is submitted and its inputs (init.exr, mask.png, target.*). So a
run is reproduced by ``vdm-mitsuba generate --config runs/ID/brush.toml``, and a stopped one
continues from a terminal with ``vdm-mitsuba generate --config runs/ID/run.toml --out
runs/ID/brush.exr --resume`` (``fit`` alike), or from the page.

Every page and API call shares one RunQueue; a run's state lives in its folder, so a studio
started again finds its runs: a queued one is queued again, one that was running when the
studio was killed shows as interrupted (with its checkpoint, if one was written).
"""
import dataclasses
import gc
import json
import queue
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from .. import api
from ..config import RunConfig
from ..errors import InputError, Interrupted, speaking, spoken
from ..exchange.atomic import atomic_path
from ..jobs.recorded import recorded_run
from ..naming import slug
from ..runs.folder import DONE, ENDED, FAILED, INTERRUPTED, QUEUED, RUNNING, RunFolder
from ..wording import Namer

REQUEST = ("id", "command", "snapshot_every", "half", "title", "route")  # what run.json holds


@dataclass
class Run:
    """One run: its request (run.json), its state as its status file says (``rate`` in
    iterations per second, this session), and its run folder."""

    id: str
    command: str  # generate or fit
    snapshot_every: int
    half: bool = False
    title: str = ""  # the prompt, or the uploaded target's file name
    route: str = ""  # a finished fit's: bake or optimise (brush.info's method)
    state: str = QUEUED
    iteration: int = 0
    total: int = 0
    message: str = ""
    reason: dict | None = None  # a failure's error as data (its status's reason), for the page to word
    rate: float = 0.0
    resume: bool = field(default=False, repr=False)
    folder: Path = field(default=None, repr=False)
    outputs: RunFolder = field(init=False, repr=False)  # where the API writes, checked once here

    def __post_init__(self):
        self.outputs = RunFolder(self.folder / "brush.exr", self.half, self.snapshot_every)

    @property
    def vdm(self) -> Path:
        return self.outputs.vdm

    @property
    def config_path(self) -> Path:
        return self.folder / "run.toml"

    @property
    def checkpoint(self) -> Path:
        return self.outputs.checkpoint

    @property
    def snapshots(self) -> list[Path]:
        """The snapshot EXRs written so far, oldest first."""
        return self.outputs.snapshot_files()

    @property
    def preview(self) -> Path:
        return self.outputs.preview

    @property
    def eta(self) -> float | None:
        """Seconds left at this session's rate, or None before it is known."""
        return (self.total - self.iteration) / self.rate if self.rate > 0 else None

    def config(self) -> RunConfig:
        return RunConfig.load(self.config_path)

    def save(self) -> None:
        """run.json, the request, and the status file, its state."""
        with atomic_path(self.folder / "run.json") as tmp:
            tmp.write_text(json.dumps({key: getattr(self, key) for key in REQUEST}, indent=1))
        self.outputs.write_status(self.state, self.iteration, self.total, self.message, reason=self.reason)

    @classmethod
    def load(cls, folder: Path) -> "Run":
        run = cls(**json.loads((folder / "run.json").read_text()), folder=folder)
        try:
            status = run.outputs.status()
        except InputError as err:  # a damaged status file: the run is shown failed, with why
            status = None
            run.state, run.message = FAILED, str(err)
        if status is not None:
            run.state, run.iteration, run.total, run.message, run.reason = status.state, status.iteration, \
                status.total, status.message, status.reason
        return run


class RunQueue:
    """The studio's runs, run one at a time in submission order by a worker thread.

    A running run is stopped as any run is, by its folder's stop file (``RunFolder.request_stop``),
    so a stop asked for from a terminal stops it too; ``shutdown`` stops the running one that way.
    ``names``: the door's names of keywords (a ``Namer``), which its notes and messages are worded in.
    """

    def __init__(self, root: Path, names: Namer | None = None):
        self.root = Path(root) / "runs"
        self.names = names
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Condition()
        self._pending: queue.Queue = queue.Queue()
        self._guides: dict = {}
        self.runs: dict[str, Run] = {}
        for folder in sorted(p for p in self.root.iterdir() if (p / "run.json").is_file()):
            run = Run.load(folder)
            if run.state == RUNNING:  # the studio was killed during it
                run.state, run.message = INTERRUPTED, "the studio stopped during this run"
                run.save()
            self.runs[run.id] = run
        for run in self.runs.values():
            if run.state == QUEUED:
                self._pending.put(run.id)
        self._worker = threading.Thread(target=self._work, name="vdm-mitsuba runs", daemon=True)
        self._worker.start()

    def new_folder(self, title: str) -> Path:
        """An empty folder for a run about ``title`` (its id is the folder's name)."""
        with self._lock:
            number = 1 + max((int(p.name.split("-")[0]) for p in self.root.iterdir() if p.name[:4].isdigit()),
                             default=0)
            folder = self.root / f"{number:04d}-{slug(title)}"
            folder.mkdir()
        return folder

    def submit(self, folder: Path, command: str, config: RunConfig, snapshot_every: int, half: bool = False,
               title: str | None = None) -> Run:
        """Queues ``command`` (generate or fit) with ``config``; outputs go to ``folder``. ``title``
        names the run on the page (default the prompt, or the target's file name)."""
        if title is None:
            title = config.guidance.prompt if command == "generate" else Path(config.fit.target).name
        run = Run(folder.name, command, snapshot_every, half, title, total=config.optim.iterations, folder=folder)
        with atomic_path(run.config_path) as tmp:
            tmp.write_text(config.to_toml())
        with self._lock:
            run.save()
            self.runs[run.id] = run
            self._lock.notify_all()
        self._pending.put(run.id)
        return run

    def stop(self, run_id: str) -> None:
        """Asks ``run_id`` to stop: a running run saves its checkpoint, a queued one never starts."""
        with self._lock:
            run = self.runs[run_id]
            if run.state == RUNNING:
                run.outputs.request_stop()
            elif run.state == QUEUED:
                self._set(run, INTERRUPTED, "stopped before it started")

    def resume(self, run_id: str) -> Run:
        """Queues a stopped run again, to continue from its checkpoint (or start over without one)."""
        with self._lock:
            run = self.runs[run_id]
            if run.state != INTERRUPTED:
                raise InputError(f"run {run_id} is {run.state}: only an interrupted run can be resumed")
            run.outputs.clear_stop()  # a stop asked for before (then the studio was killed, say) is answered
            run.resume = run.checkpoint.is_file()
            self._set(run, QUEUED, "resuming" if run.resume else "starting over (no checkpoint was saved)")
        self._pending.put(run_id)
        return run

    def wait(self, run_id: str, timeout: float | None = None) -> Run:
        """Blocks until ``run_id`` is done, failed or interrupted; returns it."""
        with self._lock:
            self._lock.wait_for(lambda: self.runs[run_id].state in ENDED, timeout)
            return self.runs[run_id]

    def shutdown(self, timeout: float = 60.0) -> None:
        """Stops the running run (its checkpoint saved) and the worker; queued runs stay queued."""
        with self._lock:
            for run in self.runs.values():
                if run.state == RUNNING:
                    run.outputs.request_stop()
        self._pending.put(None)
        self._worker.join(timeout)

    def _set(self, run: Run, state: str, message: str = "", reason: dict | None = None) -> None:
        run.state, run.message, run.reason = state, message, reason
        run.save()
        self._lock.notify_all()

    def _work(self) -> None:
        while (run_id := self._pending.get()) is not None:
            with self._lock:
                run = self.runs[run_id]
                if run.state != QUEUED:
                    continue
                self._set(run, RUNNING)
            self._execute(run)
            # Whatever cyclic garbage a run leaves is freed here, on the thread that ran Dr.Jit, not by
            # a server thread's collection while the next run is inside Dr.Jit (docs/fidelity.md,
            # "Freed where it was made").
            gc.collect()

    def _execute(self, run: Run) -> None:
        first = None  # (iteration, time) of the first callback

        def progress(iteration, loss, brush):
            nonlocal first
            now = time.monotonic()
            first = (iteration, now) if first is None else first
            run.iteration, run.rate = iteration, (iteration - first[0]) / max(now - first[1], 1e-9)

        try:
            config, outputs = run.config(), dataclasses.replace(run.outputs, resume=run.resume)
            guide = api.cached_guide(config, self._guides) if run.command == "generate" else None
            with speaking(self.names):  # the model's notes and a fit's, as the page names things
                brush = recorded_run(run.command, config, outputs, guide, progress)
                # a fit says what it did: its route and why, how it read the mesh's frame, how close it came
                said = [spoken(line) for line in (brush.info.get("note"), brush.info.get("frame"),
                                                  outputs.status().message) if line]
            run.iteration, run.route = brush.info["iteration"], brush.info.get("method", "")
            with self._lock:
                self._set(run, DONE, "; ".join(said))
        except Interrupted as stop:
            run.iteration = stop.iteration
            with self._lock:
                self._set(run, INTERRUPTED, str(stop))
        except InputError as err:  # the line the artist can act on, without the exception's name
            with self._lock:
                self._set(run, FAILED, str(err), err.fields())
        except Exception as err:  # a run's crash must not end the worker; the page shows it
            traceback.print_exc()
            with self._lock:
                self._set(run, FAILED, f"{type(err).__name__}: {err}")
