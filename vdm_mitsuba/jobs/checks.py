"""One check before any run (diffusers' ``check_inputs`` habit): everything a run of a config
will read, checked before anything is written, so every door (the API, the CLI, a batch, the
studio, the Blender extension) refuses the same inputs with the same message.

    vm.check_run("generate", config)   # config: a resolved RunConfig (vdm_mitsuba.config.resolve_config)
"""
from pathlib import Path

from ..config import FitConfig, RunConfig
from ..errors import InputError

COMMANDS = ("generate", "fit", "pick")
SECTION = {"generate": "guidance", "fit": "fit", "pick": "pick"}


def check_run(command: str, config: RunConfig, given: dict | None = None):
    """Refuses a ``generate``, ``fit`` or ``pick`` run of ``config`` that would fail on its inputs:
    the config's sections (each field is checked where it is built), the guidance's prompt, CFG
    scale and negative prompt (no model needed), and the files it reads (init, mask, fit's
    target; pick's sculpt, base and faces, or those ``given`` in memory, by keyword).
    Returns fit's target as read (``check_target``) or pick's inputs (a
    vdm_mitsuba.fitting.pick.PickInputs), so the run need not read them again; else None."""
    from ..initial import initial_vdm, load_mask

    if command not in COMMANDS:
        raise InputError(f"command {command!r}: expected generate, fit or pick")
    if not isinstance(config, RunConfig):
        raise InputError(f"config {type(config).__name__}: expected a RunConfig (vdm_mitsuba.config.resolve_config)")
    section = SECTION[command]
    if getattr(config, section) is None:
        raise InputError(f"{command}: expected a config with a [{section}] section")
    if command == "pick":
        from ..fitting.pick import read_inputs

        return read_inputs(config.pick, given)
    target = None
    if command == "generate":
        from ..guidance import check_inputs

        g = config.guidance
        check_inputs(g.name, g.prompt, g.cfg_scale, g.negative_prompt)
    elif config.fit.target:
        target = check_target(config.fit.target, config.fit)
    grid = config.grid
    if grid.init not in ("zero", "spike"):
        initial_vdm(grid.init, grid.resolution, grid.init_axes)
    if grid.mask:
        load_mask(grid.mask, grid.resolution)
    return target


def check_target(target, fit: FitConfig | None = None):
    """The target of a fit as fit reads it (a vdm_mitsuba.fitting.targets.Target: vertices (V, 3), faces
    (F, 3), displaced-vertex flags (V,) in brush space, and how a mesh's frame was read): a path
    (.exr VDM, .ply / .obj sculpted plane, its frame read as ``fit`` says), an (H, W, 3) VDM array
    or a (vertices, faces) pair; or raises the InputError fit would."""
    from ..fitting.targets import DEFAULT_FIT, load_target, target_from_arrays

    fit = DEFAULT_FIT if fit is None else fit
    return load_target(target, fit) if isinstance(target, (str, Path)) else target_from_arrays(target, "target", fit)
