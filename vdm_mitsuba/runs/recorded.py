"""A recorded run: a ``generate`` or ``fit`` of a resolved config into a run folder, with its
status file kept as it goes, and a preview when it is done. Every door that runs brushes it
does not wait for (a batch, here or on Ray; the studio's queue) runs them through this one
function, so a run's folder reads the same whoever made it:

    folder = RunFolder(Path("out/horn.exr"), snapshot_every=500)
    brush = recorded_run("generate", config, folder, guide)

OUT.status.json goes ``running`` (iteration, total, pid at each iteration) -> ``done`` (EXR,
TOML, preview OUT.png written), or ``interrupted`` (its checkpoint saved) or ``failed`` with the
error's line; the exception is raised on.
"""
from ..brush import Brush
from ..config import RunConfig
from ..errors import Interrupted
from .folder import DONE, FAILED, INTERRUPTED, RUNNING, Callback, RunFolder


def recorded_run(command: str, config: RunConfig, folder: RunFolder, guide=None,
                 callback: Callback | None = None, threads: int | None = None) -> Brush:
    """Runs ``command`` (generate or fit) of ``config`` into ``folder`` (which must name an EXR),
    from its checkpoint when ``folder.resume``; ``guide`` a loaded ``vm.Guide`` for generate
    (None: loaded for this run). ``callback`` as for ``vm.generate``; ``threads``: torch's thread
    count (None: a resumed checkpoint's, else torch's now; either is recorded in the brush's
    TOML). Returns the brush; for a fit, the status's message says how far it lies from the target."""
    from ..api import fit_from_config, generate_from_config
    from .checks import check_run

    target = check_run(command, config)  # fit's, read once
    total = config.optim.iterations
    folder.write_status(RUNNING, 0, total)

    def progress(iteration, loss, brush):
        folder.write_status(RUNNING, iteration, total)
        return callback(iteration, loss, brush) if callback is not None else None

    try:
        if command == "generate":
            brush, message = generate_from_config(config, folder, guide, progress, threads), ""
        else:
            brush = fit_from_config(config, folder, progress, target, threads)
            distance = brush.info["distance"]
            message = f"distance to the target: mean {distance['mean']:.4g}, max {distance['max']:.4g} radii"
        brush.preview(folder.preview)
    except Interrupted as stop:
        folder.write_status(INTERRUPTED, stop.iteration, total, str(stop))
        raise
    except Exception as err:
        status = folder.status()
        folder.write_status(FAILED, status.iteration if status else 0, total, f"{type(err).__name__}: {err}")
        raise
    folder.write_status(DONE, brush.info["iteration"], total, message)
    return brush
