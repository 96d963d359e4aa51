"""The generate stage run into a run folder: a diffusion model loaded once (``Guide``), and a brush
from text under its score distillation (``generate_from_config``; vm.generate and a recorded run
call it)."""
from dataclasses import dataclass

from .backend import check_device
from .brush import Brush
from .config import RunConfig, check_device_precision
from .diffusion import DEFAULT_MODEL, GUIDANCE_NAMES
from .errors import InputError
from .runs.folder import Callback, RunFolder, run_job, run_threads, torch_threads


@dataclass(frozen=True)
class Guide:
    """A diffusion model loaded once, to guide any number of ``generate`` runs.

    Its modules are frozen (eval mode, no gradients of their own), so a run leaves nothing in
    them: the same arguments give the same brush whatever ran before.
    """

    components: object  # vdm_mitsuba.guidance.DiffusionComponents
    model: str
    device: str = "cpu"
    precision: str = "fp32"
    guidance: str = "se-sds"


def load_guide(model: str = DEFAULT_MODEL, *, device: str = "cpu", precision: str = "fp32",
               guidance: str = "se-sds") -> Guide:
    """Loads ``model`` (a hub id in the local cache, or a diffusers folder) for ``generate``.

    device: 'cpu' or 'cuda'.  precision: one of PRECISIONS for the UNet and VAE.
    guidance: the default guidance of runs with this guide (se-sds, sds or csd).
    """
    check_device_precision(device, precision)
    if guidance not in GUIDANCE_NAMES:
        raise InputError.bad_value("guidance", guidance, f"one of {', '.join(GUIDANCE_NAMES)}")
    check_device(device)
    from .guidance import load_components, model_dtype  # diffusers: once the device is known to run

    components = load_components(str(model), device, model_dtype(precision))
    return Guide(components, str(model), device, precision, guidance)


def cached_guide(config: RunConfig, cache: dict) -> Guide:
    """The guide for ``config``'s model, device and precision, loaded once and kept in ``cache``
    (a batch worker's or the studio's) for the runs after."""
    g = config.guidance
    key = (g.model, config.render.device, g.precision)
    if key not in cache:
        cache[key] = load_guide(g.model, device=config.render.device, precision=g.precision)
    return cache[key]


def generate_from_config(config: RunConfig, outputs: RunFolder, guide: Guide | None = None,
                         callback: Callback | None = None, threads: int | None = None) -> Brush:
    """``generate`` for a resolved config (vdm_mitsuba.jobs.recorded calls this), under torch's
    ``threads`` (``jobs.run_threads``: a resumed checkpoint's, else these, else torch's now)."""
    with torch_threads(run_threads(outputs, threads)):
        return _generate(config, outputs, guide, callback)


def _generate(config: RunConfig, outputs: RunFolder, guide: Guide | None, callback: Callback | None) -> Brush:
    from .guidance import make_guidance

    g, device = config.guidance, config.render.device
    own = guide is None
    if own:
        guide = load_guide(g.model, device=device, precision=g.precision, guidance=g.name)
    elif (guide.model, guide.device, guide.precision) != (g.model, device, g.precision):
        raise InputError(f"the guide ({guide.model}, {guide.device}, {guide.precision}) does not match the config "
                         f"({g.model}, {device}, {g.precision})")
    loss = make_guidance(g.name, guide.components, g.prompt, g.cfg_scale, g.use_template, g.negative_prompt)
    if own:  # the loss keeps the UNet and VAE; a guide of this run alone lets the text encoder (1.4 GB) go
        del guide
    return run_job(config, loss, outputs, callback)
