"""The table of stages: each command a door runs, defined once. Its config (sections, positional
input, defaults: vdm_mitsuba.config.COMMANDS), the check that reads its inputs before anything is
written, the run that makes the brush into a run folder, and the line a finished run's status
says. check_run, recorded_run and the API look a stage up here; none of them names a stage's
module.

    stage = STAGES["fit"]
    inputs = stage.check(config, None)           # raises the InputError every door shows
    brush = stage.run(config, folder, inputs)    # a Brush, written into folder when it names one
"""
from pathlib import Path
from typing import Callable, NamedTuple

from ..brush import Brush
from ..config import COMMANDS, Command, FitConfig, RunConfig


class Stage(NamedTuple):
    """One command: ``config`` its config's shape; ``check(config, given)`` reads and checks what
    the run reads (``given``: inputs in memory, by keyword) and returns it for the run;
    ``run(config, folder, inputs, callback, threads, guide)`` makes the brush (harvest's: its list
    of brushes, written into an output folder, ``callback`` saying each); ``finished(brush)``
    the line a recorded run's OUT.status.json says of it (None: the run writes its own status, as a
    pick, a single bake, and each of harvest's picks do)."""

    name: str
    config: Command
    check: Callable
    run: Callable
    finished: Callable[[Brush], str] | None


def check_target(target, fit: FitConfig | None = None):
    """The target of a fit as fit reads it (a vdm_mitsuba.fitting.targets.Target: vertices (V, 3), faces
    (F, 3), displaced-vertex flags (V,) in brush space, and how a mesh's frame was read): a path
    (.exr VDM, .ply / .obj sculpted plane, its frame read as ``fit`` says), an (H, W, 3) VDM array
    or a (vertices, faces) pair; or raises the InputError fit would."""
    from ..fitting.targets import DEFAULT_FIT, load_target, target_from_arrays

    fit = DEFAULT_FIT if fit is None else fit
    return load_target(target, fit) if isinstance(target, (str, Path)) else target_from_arrays(target, "target", fit)


def _check_grid(config: RunConfig) -> None:
    """The files an optimisation starts from: its initial shape and region mask."""
    from ..initial import initial_vdm, load_mask

    grid = config.grid
    if grid.init not in ("zero", "spike"):
        initial_vdm(grid.init, grid.resolution, grid.init_axes)
    if grid.mask:
        load_mask(grid.mask, grid.resolution)


def _check_generate(config: RunConfig, given=None):
    from ..guidance import check_inputs

    g = config.guidance
    check_inputs(g.name, g.prompt, g.cfg_scale, g.negative_prompt)
    _check_grid(config)


def _check_fit(config: RunConfig, given=None):
    target = check_target(config.fit.target, config.fit) if config.fit.target else None
    _check_grid(config)
    return target


def _check_pick(config: RunConfig, given=None):
    from ..fitting.pick import read_inputs

    return read_inputs(config.pick, given)


def _check_harvest(config: RunConfig, given=None):
    from ..fitting.harvest import read_sculpt

    return read_sculpt(config.harvest, given)


def _run_generate(config, folder, inputs=None, callback=None, threads=None, guide=None) -> Brush:
    from ..generating import generate_from_config

    return generate_from_config(config, folder, guide, callback, threads)


def _run_fit(config, folder, inputs=None, callback=None, threads=None, guide=None) -> Brush:
    from ..fitting.run import fit_from_config

    return fit_from_config(config, folder, callback, inputs, threads)


def _run_pick(config, folder, inputs=None, callback=None, threads=None, guide=None) -> Brush:
    from ..fitting.run import pick_from_config

    return pick_from_config(config, folder, inputs)


def _run_harvest(config, folder, inputs=None, callback=None, threads=None, guide=None) -> list:
    """Harvest's brushes, written into ``folder`` (an output folder; None: nothing written);
    ``callback`` called with each line to say."""
    from ..fitting.harvest import harvest_from_config

    return harvest_from_config(config, folder, inputs, callback or (lambda line: None))


def _fit_finished(brush: Brush) -> str:
    distance = brush.info["distance"]
    return f"distance to the target: mean {distance['mean']:.4g}, max {distance['max']:.4g} radii"


STAGES = {
    "generate": Stage("generate", COMMANDS["generate"], _check_generate, _run_generate, lambda brush: ""),
    "fit": Stage("fit", COMMANDS["fit"], _check_fit, _run_fit, _fit_finished),
    "pick": Stage("pick", COMMANDS["pick"], _check_pick, _run_pick, None),
    "harvest": Stage("harvest", COMMANDS["harvest"], _check_harvest, _run_harvest, None),
}
