"""A recorded run: a ``generate`` or ``fit`` of a resolved config into a run folder, with its
status file kept as it goes. Every door runs brushes into a folder through this one function
(``vm.generate`` and ``vm.fit`` with ``out``, so the CLI; a batch, here or on Ray; the studio's
queue), so a run's folder reads the same whoever made it and any client can follow it:

    folder = RunFolder(Path("out/horn.exr"), snapshot_every=500)
    brush = recorded_run("generate", config, folder, guide)

OUT.status.json goes ``running`` (iteration, total, loss, the latest snapshot and the checkpoint,
pid; at each iteration) -> ``done`` (EXR and TOML written, and a preview OUT.png when asked),
or ``interrupted`` (its checkpoint saved; a stop file OUT.stop asks for it), or ``failed`` with
the reason (the InputError's fields); the exception is raised on. A bad input found before the
first iteration (the checks, the model, the device) is a refusal: the status is left as it was
before the run, as everything else is.
"""
import contextlib

from ..brush import Brush
from ..config import RunConfig
from ..errors import InputError, Interrupted, WriteFailed
from ..runs.folder import DONE, FAILED, INTERRUPTED, RUNNING, Callback, RunFolder
from .stages import STAGES


def recorded_run(command: str, config: RunConfig, folder: RunFolder, guide=None,
                 callback: Callback | None = None, threads: int | None = None, target=None,
                 preview: bool = True) -> Brush:
    """Runs stage ``command`` (generate or fit, vdm_mitsuba.jobs.stages.STAGES) of ``config`` into
    ``folder``, from its checkpoint when ``folder.resume``; ``guide`` a loaded ``vm.Guide`` for
    generate (None: loaded for this run). ``callback`` as for ``vm.generate``; ``threads``: torch's
    thread count (None: a resumed checkpoint's, else torch's now; either is recorded in the
    brush's TOML); ``target``: fit's target given in memory (a vdm_mitsuba.fitting.targets.Target),
    else read from the config; ``preview``: write OUT.png when done. A folder without an EXR keeps
    no status. Returns the brush; for a fit, the status's message says how far it lies from the
    target. The folder's hold (OUT.hold) is held from the check to the end."""
    from .checks import check_run

    read = check_run(command, config)  # fit's target, read once
    with folder.hold():  # before anything of the folder is read or written
        return _recorded(STAGES[command], config, folder, guide, callback, threads, target, preview, read)


def _recorded(stage, config, folder, guide, callback, threads, target, preview, read) -> Brush:
    total = config.optim.iterations
    recording = folder.vdm is not None
    before = folder.status() if recording else None
    latest = {"iteration": 0}  # what the status says of the run so far

    def progress(iteration, loss, brush):
        latest.update(iteration=iteration, loss=float(loss), **folder.latest_snapshot())
        latest["checkpoint"] = folder.kept_checkpoint()
        folder.write_status(RUNNING, **latest, total=total)
        return callback(iteration, loss, brush) if callback is not None else None

    if recording:
        folder.write_status(RUNNING, 0, total, **folder.latest_snapshot())
    try:
        brush = stage.run(config, folder, read if target is None else target, progress if recording else callback,
                          threads, guide)
        message = stage.finished(brush)
        if preview and recording:
            brush.preview(folder.preview)
    except Interrupted as stop:
        if recording:
            folder.write_status(INTERRUPTED, **dict(latest, iteration=stop.iteration,
                                                    checkpoint=folder.kept_checkpoint()), total=total,
                                message=str(stop))
        raise
    except Exception as err:
        if not recording:
            raise
        refused = isinstance(err, InputError) and not isinstance(err, WriteFailed) and latest["iteration"] == 0
        reason = err.fields() if isinstance(err, InputError) else {"message": f"{type(err).__name__}: {err}"}
        with contextlib.suppress(WriteFailed):  # where it can still be written (a full disk: err says so)
            if refused:  # refused before it began: as it was
                folder.put_status(before)
            else:
                folder.write_status(FAILED, **latest, total=total, message=reason["message"], reason=reason)
        raise
    if recording:
        folder.clear_stop()  # a stop asked for as it ended is not the next run's
        folder.write_status(DONE, brush.info["iteration"], total, message, loss=latest.get("loss"),
                            **folder.latest_snapshot())
    return brush
