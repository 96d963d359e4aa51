"""Many brushes from a list of prompts: one after another here, or one Ray task per brush.

    from vdm_mitsuba.jobs.batch import run_batch
    from vdm_mitsuba.jobs.prompt_file import read_prompts
    rows = run_batch(read_prompts("prompts.txt"), "out/horns", iterations=2000, device="cuda", ray="10.0.0.5:6379")

A prompt file (vdm_mitsuba.jobs.prompt_file) holds one prompt a line, each with its own run options
after a ``|`` if it has any.

Under DIR each brush gets NAME.exr, NAME.toml (its resolved settings: ``generate --config
NAME.toml`` remakes it), NAME.png (``Brush.preview``), its snapshots and, while it runs,
NAME.checkpoint.npz, and NAME.status.json (a recorded run's status: state, iteration, total,
pid; vdm_mitsuba.jobs.recorded); NAME is a slug of the prompt. DIR/results.json and results.md get a
row per finished brush (``eval``'s figures
without CLIP, its seconds). A rerun keeps finished brushes (EXR, TOML and PNG present) and
continues interrupted ones from their checkpoints, to the brush an uninterrupted run makes.

Locally the model is loaded once and the brushes run one after another. With ``ray`` (a
cluster's HOST:PORT, or 'auto' for a Ray started here) each brush is a task needing one GPU
(device cuda) or one CPU; a worker process loads the model once for all the brushes it runs;
a task whose worker dies is retried and continues from the brush's last checkpoint, so DIR
must be a folder every node reads and writes at the same path.
"""
import contextlib
import dataclasses
import importlib.util
import json
import os
import socket
import time
from pathlib import Path
from typing import Callable

from ..config import SNAPSHOT_EVERY, RunConfig, resolve_config
from ..errors import InputError
from ..exchange.atomic import check_output_folder, check_output_path
from ..naming import config_path
from ..runs.folder import RunFolder
from ..wording import Words, bare, setting
from .prompt_file import Entry, absolute

RETRIES = 3  # times a brush whose worker died is started again (from its checkpoint)
CONNECT_TIMEOUT = 5.0  # seconds to wait for a Ray head's port to answer


def entry_configs(entries: list[Entry], config=None, **options) -> list[RunConfig]:
    """Each entry's resolved config: ``config`` and ``options`` for all, then its overrides;
    each checked as its run will read it (``check_run``: prompt, files; no model needed)."""
    from .checks import check_run

    configs = []
    for entry in entries:
        try:
            run = resolve_config("generate", entry.prompt, config, **{**options, **entry.overrides})
            check_run("generate", run)
        except InputError as err:
            raise err.at(entry.where or entry.name) from None
        configs.append(run)
    return configs


def brush_row(entry: Entry, exr: Path, seconds: float | None) -> dict:
    """The results row of finished brush ``exr``: ``eval``'s figures (no CLIP score), its seconds."""
    from ..evaluation import evaluate_vdm
    from ..exchange.images import read_exr

    figures = evaluate_vdm(read_exr(exr), entry.prompt, None, note="not scored: vdm-mitsuba eval --clip")
    return {"brush": entry.name, "where": entry.where, "seconds": seconds, **figures}


class Results:
    """DIR/results.json and DIR/results.md: a row per finished brush in prompt order, rewritten
    atomically as each one is added; rows of a table already there are kept."""

    def __init__(self, folder: Path, entries: list[Entry]):
        self.json = folder / "results.json"
        self.order = {entry.name: k for k, entry in enumerate(entries)}
        self.rows = {}
        if self.json.is_file():
            try:
                saved = json.loads(self.json.read_text())["brushes"]
                self.rows = {row["brush"]: row for row in saved if row["brush"] in self.order}
            except (ValueError, KeyError, TypeError) as err:
                raise InputError(f"{self.json}: expected a batch's results table ({err}); "
                                 "move it away to rebuild it from the brushes") from None

    def add(self, row: dict) -> None:
        from ..evaluation import markdown_table, write_report

        self.rows[row["brush"]] = row
        rows = sorted(self.rows.values(), key=lambda r: self.order[r["brush"]])
        table = markdown_table(rows, "brush", (("seconds", "seconds"),))
        write_report(self.json, {"brushes": rows},
                     f"# Batch: {len(rows)} of {len(self.order)} brushes\n\n{table}")


def brush_folder(folder: Path, entry: Entry, half: bool = False,
                 snapshot_every: int = SNAPSHOT_EVERY["generate"]) -> RunFolder:
    """The run folder of ``entry``'s brush DIR/NAME.exr, resuming from its checkpoint when there is one."""
    run = RunFolder(folder / f"{entry.name}.exr", half, snapshot_every)
    return dataclasses.replace(run, resume=run.checkpoint.is_file())


def make_brush(entry: Entry, config: RunConfig, folder: Path, guide, half: bool = False,
               snapshot_every: int = SNAPSHOT_EVERY["generate"], callback: Callable | None = None) -> dict:
    """Runs one brush to DIR/NAME.exr, .toml and .png as a recorded run (from its checkpoint when
    there is one); returns its results row. ``callback`` as for ``vm.generate``."""
    from .recorded import recorded_run

    run = brush_folder(folder, entry, half, snapshot_every)
    start = time.perf_counter()
    try:
        recorded_run("generate", config, run, guide, callback)
    except InputError as err:
        if run.resume:  # a checkpoint left by a run with other settings
            raise err.at(run.vdm.name, "; delete it to start this brush afresh") from None
        raise
    return brush_row(entry, run.vdm, round(time.perf_counter() - start, 2))


# --- Ray: one task per brush, the model cached per worker process ---

_GUIDES = {}  # in a worker process: (model, device, precision) -> the Guide its brushes share


def _worker_guide(config: RunConfig):
    from ..generating import cached_guide

    return cached_guide(config, _GUIDES)


def _brush_task(entry: Entry, config: RunConfig, folder: str, half: bool, snapshot_every: int) -> dict:
    """A Ray task: one brush, with its worker's cached model."""
    return make_brush(entry, config, Path(folder), _worker_guide(config), half, snapshot_every)


@contextlib.contextmanager
def ray_session(address: str):
    """Joins the Ray cluster at HOST:PORT (its head's GCS port), or starts one here for 'auto';
    yields the ray module and disconnects (or stops the one started) at the end. A port that
    does not answer within CONNECT_TIMEOUT seconds is an InputError, before Ray is asked
    to do anything."""
    import logging

    if importlib.util.find_spec("ray") is None:
        raise InputError(Words(bare("ray"), ": Ray is not installed here; pip install 'vdm-mitsuba[ray]' "
                               "(scripts/setup.sh does)"))
    if address != "auto":
        host, colon, port = address.rpartition(":")
        if not colon or not host or not port.isdigit():
            raise InputError.bad_value("ray", address, "HOST:PORT of a Ray head (e.g. 10.0.0.5:6379) or auto")
        try:
            socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT).close()
        except OSError as err:
            raise InputError(Words(setting("ray", address), f": no Ray cluster answers there "
                                   f"({err.strerror or err}); start one with 'ray start --head', or use 'auto'")) \
                from None
    import ray

    if address == "auto":  # 'local': a new Ray on this machine, never one found through RAY_ADDRESS
        ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False, logging_level=logging.WARNING,
                 log_to_driver=False, configure_logging=False)
    else:
        try:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False, configure_logging=False)
        except (ConnectionError, ray.exceptions.AuthenticationError) as err:  # a port that is not a Ray head, a token
            raise InputError.bad_value("ray", address, f"a Ray cluster to join there ({str(err).splitlines()[0]})") \
                from None
    try:
        yield ray
    finally:
        ray.shutdown()


def run_on_ray(ray, jobs: list[tuple[Entry, RunConfig]], folder: Path, half: bool, snapshot_every: int,
               on_row: Callable[[Entry, dict], None]) -> None:
    """Runs ``jobs`` as tasks on the connected Ray (``ray_session``), calling ``on_row`` as each finishes."""
    device = jobs[0][1].render.device
    resources = {"num_gpus": 1} if device == "cuda" else {"num_cpus": 1}
    # max_calls=0: a worker keeps its process (and model) for any number of brushes; Ray's
    # default for GPU tasks is a new process per task.
    task = ray.remote(max_retries=RETRIES, max_calls=0, **resources)(_brush_task)
    pending = {task.remote(entry, config, str(folder), half, snapshot_every): entry for entry, config in jobs}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        entry = pending.pop(done[0])
        try:
            row = ray.get(done[0])
        except ray.exceptions.RayTaskError as err:
            if isinstance(err.cause, InputError):
                raise err.cause.at(entry.where or entry.name) from None
            raise RuntimeError(f"{entry.name}: its task failed: {err.cause!r}") from None
        on_row(entry, row)


def run_batch(entries: list[Entry], out, *, ray: str | None = None, library=None, config=None, half: bool = False,
              snapshot_every: int = SNAPSHOT_EVERY["generate"], callback: Callable | None = None,
              report: Callable[[str], None] | None = None, **options) -> list[dict]:
    """Makes each entry's brush under folder ``out`` (made if missing) and returns the results
    rows in entry order.

    ray     : None to run here one brush after another; a Ray head's HOST:PORT; or 'auto'.
    library : a NAME.blend to write the finished brushes into as a Blender asset library.
    config, options: ``vm.generate``'s settings for every entry (its overrides win).
    callback: ``callback(entry, iteration, loss, brush)`` after each iteration of a local run.
    report  : receives a line as each brush is kept, started or finished.
    Every entry, setting and output path is checked before the first brush starts.
    """
    report = report or (lambda line: None)
    # 1. Check: the folder, the entries, the library and every entry's run, before anything is written.
    folder, library = check_outputs(entries, out, library)
    options = {key: absolute(key, value, Path.cwd()) for key, value in options.items()}
    configs = entry_configs(entries, config, **options)
    if library is not None:
        check_library_sizes(entries, configs)
    # 2. Plan: the finished brushes are kept, the others run (from their checkpoints, if any).
    pending = [k for k, entry in enumerate(entries) if not (folder.is_dir() and brush_folder(folder, entry).finished())]
    results = Results(folder, entries) if folder.is_dir() else None  # a broken table fails before Ray starts
    if pending and ray is None:
        from ..backend import check_device

        check_device(configs[pending[0]].render.device)
    with ray_session(ray) if pending and ray is not None else contextlib.nullcontext() as cluster:
        folder.mkdir(parents=True, exist_ok=True)
        results = results or Results(folder, entries)
        runs = [brush_folder(folder, entry, half, snapshot_every) for entry in entries]

        def line(k: int, text: str) -> None:
            report(f"[{k + 1}/{len(entries)}] {text}")

        def finished(k: int, row: dict) -> None:
            results.add(row)
            line(k, f"{entries[k].name}: done in {row['seconds']:.1f} s, "
                    f"self-intersection {100 * row['self_intersection']:.2f} %")

        def started(k: int, queued: str = "") -> None:
            line(k, f"{entries[k].name}: {entries[k].prompt}{queued}{resuming(runs[k])}")

        for k, run in enumerate(runs):
            if k not in pending:
                line(k, f"kept {run.vdm.name}{settings_note(run.vdm, configs[k])}")
                if entries[k].name not in results.rows:
                    results.add(brush_row(entries[k], run.vdm, None))
        # 3. Run: one Ray task per brush, or here one after another with the model loaded once.
        if pending and cluster is not None:
            for k in pending:
                started(k, " (queued)")
            index = {entries[k].name: k for k in pending}
            run_on_ray(cluster, [(entries[k], configs[k]) for k in pending], folder, half, snapshot_every,
                       lambda entry, row: finished(index[entry.name], row))
        elif pending:
            from ..generating import load_guide

            g, device = configs[pending[0]].guidance, configs[pending[0]].render.device
            guide = load_guide(g.model, device=device, precision=g.precision)  # once, for every brush
            for k in pending:
                started(k)
                each = None if callback is None else (lambda *args, entry=entries[k]: callback(entry, *args))
                finished(k, make_brush(entries[k], configs[k], folder, guide, half, snapshot_every, each))
    # 4. Library: the finished brushes as one Blender asset library.
    if library is not None:
        from ..assets.library import write_library

        written = write_library([folder / f"{entry.name}.exr" for entry in entries], library)
        report(f"wrote {written.path} ({len(written.brushes)} brushes); in Blender add {written.path.parent.resolve()} "
               "in Preferences > File Paths > Asset Libraries")
    return [results.rows[entry.name] for entry in entries]


def check_outputs(entries: list[Entry], out, library) -> tuple[Path, Path | None]:
    """The batch's folder (absolute) and library path, checked: a folder or nothing at ``out``,
    at least one entry, no two brushes of one name, a writable NAME.blend."""
    folder = check_output_folder(Path(out)).resolve()
    if folder.exists() and not folder.is_dir():
        raise InputError.bad_value("out", str(out), "a folder, found a file")
    if not entries:
        raise InputError("expected at least one prompt")
    repeated = sorted({e.name for e in entries if [x.name for x in entries].count(e.name) > 1})
    if repeated:
        raise InputError(f"two brushes would both be named {repeated[0]!r}")
    if library is not None:
        library = Path(library)
        if library.parent.resolve() != folder:  # DIR itself is made later
            check_output_path(library)
        if library.suffix != ".blend":
            raise InputError.bad_value("library", str(library), "a file name ending in .blend")
    return folder, library


def check_library_sizes(entries: list[Entry], configs: list[RunConfig]) -> None:
    """Refuses brushes a library cannot hold: it holds them at the sizes Blender's baker writes."""
    from ..exchange.export import check_export_resolution

    for entry, run in zip(entries, configs, strict=True):
        try:
            check_export_resolution(run.grid.resolution)
        except InputError as err:
            raise InputError(Words(bare("library"), f": {entry.where or entry.name}: {err}")) from None


def resuming(run: RunFolder) -> str:
    return ", resuming from its checkpoint" if run.checkpoint.is_file() else ""


def settings_note(exr: Path, config: RunConfig) -> str:
    """'' when the finished brush was made with ``config``, else a note naming what differs."""
    try:
        saved = RunConfig.load(config_path(exr))
    except InputError:
        return " (its TOML is not a readable run config)"
    diffs = [name for name, _, _ in config.differences(saved)]
    return f" (made with other settings: {', '.join(diffs)})" if diffs else ""
