"""One check before any run (diffusers' ``check_inputs`` habit): everything a run of a config
will read, checked before anything is written, so every door (the API, the CLI, a batch, the
studio, the Blender extension) refuses the same inputs with the same message.

    vm.check_run("generate", config)   # config: a resolved RunConfig (vdm_mitsuba.config.resolve_config)
"""
from ..config import RunConfig
from ..errors import InputError
from .stages import STAGES


def check_run(command: str, config: RunConfig, given: dict | None = None):
    """Refuses a run of stage ``command`` (vdm_mitsuba.jobs.stages.STAGES: generate, fit, pick)
    of ``config`` that would fail on its inputs: the config's sections (each field is checked
    where it is built), then the stage's own check (generate: the guidance's prompt, CFG scale
    and negative prompt, no model needed; the files a run reads: init, mask, fit's target; pick's
    sculpt, base and faces, or those ``given`` in memory, by keyword). Returns what the stage
    read (fit's target, ``check_target``; pick's inputs, a vdm_mitsuba.fitting.pick.PickInputs),
    so the run need not read it again; else None."""
    if command not in STAGES:
        raise InputError(f"command {command!r}: expected {', '.join(STAGES)}")
    if not isinstance(config, RunConfig):
        raise InputError(f"config {type(config).__name__}: expected a RunConfig (vdm_mitsuba.config.resolve_config)")
    stage = STAGES[command]
    section = stage.config.input[0]
    if getattr(config, section) is None:
        raise InputError(f"{command}: expected a config with a [{section}] section")
    return stage.check(config, given)
