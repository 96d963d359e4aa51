"""Typed, frozen configs per stage, composed into one run config.

The CLI and config files fill the same fields; each config validates itself where it is built
and names the field and the value when one is wrong. ``RunConfig.to_toml`` is written beside
every result so a brush can be reproduced.
"""
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import InputError
from .vdm import MIN_RESOLUTION

LAPLACIANS = ("cotangent", "combinatorial")
# The normal maps' space (vdm_mitsuba.render): the release's first-view clip space, each view's
# camera frame, or brush (world) space.
NORMAL_SPACES = ("release", "camera", "world")


def _require(ok: bool, name: str, value, expected: str):
    if not ok:
        raise InputError(f"{name} = {value!r}: expected {expected}")


@dataclass(frozen=True)
class GridConfig:
    """The VDM grid: resolution (pixels = vertices per side), initial shape and region mask."""

    resolution: int = 512
    init: str = "zero"  # 'zero', 'spike' or the path of an EXR VDM / PNG shape map
    mask: str = ""  # grey PNG, white = free to move; '' for none
    mask_ratio: float = 1.0  # fraction of the iterations during which the mask holds

    def __post_init__(self):
        _require(isinstance(self.resolution, int) and self.resolution >= MIN_RESOLUTION, "resolution",
                 self.resolution, f"an integer of at least {MIN_RESOLUTION}")
        _require(0.0 <= self.mask_ratio <= 1.0, "mask_ratio", self.mask_ratio, "a fraction in [0, 1]")


@dataclass(frozen=True)
class RenderConfig:
    """Cameras and normal maps per iteration (paper section 4; radius and fov from the release)."""

    resolution: int = 512
    views: int = 4
    fov: float = 45.0  # degrees
    radius: float = 2.8  # brush radii from the centre
    elevation_min: float = 10.0  # degrees; the release's sample_view_obj (the paper's text says 0)
    elevation_max: float = 60.0
    device: str = "cpu"
    normal_space: str = "release"  # one of NORMAL_SPACES

    def __post_init__(self):
        _require(isinstance(self.resolution, int) and self.resolution >= MIN_RESOLUTION, "render_resolution",
                 self.resolution, f"an integer of at least {MIN_RESOLUTION}")
        _require(isinstance(self.views, int) and self.views >= 1, "views", self.views, "at least 1")
        _require(0 < self.fov < 180, "fov", self.fov, "degrees in (0, 180)")
        _require(self.radius > 1.5, "radius", self.radius, "more than 1.5 brush radii (outside the brush)")
        _require(0 <= self.elevation_min <= self.elevation_max < 90, "elevation_min/elevation_max",
                 (self.elevation_min, self.elevation_max), "0 <= min <= max < 90 degrees")
        _require(self.device in ("cpu", "cuda"), "device", self.device, "'cpu' or 'cuda'")
        _require(self.normal_space in NORMAL_SPACES, "normal_space", self.normal_space, " or ".join(NORMAL_SPACES))

    @property
    def elevation(self) -> tuple[float, float]:
        return math.radians(self.elevation_min), math.radians(self.elevation_max)


@dataclass(frozen=True)
class OptimConfig:
    """Sobolev-preconditioned uniform Adam (authors' release: lr 0.005, x0.9 / 500, clip 20, seed 201)."""

    iterations: int = 10000
    lr: float = 0.005
    lam: float = 15.0  # lambda of (I + lambda L)
    laplacian: str = "cotangent"  # of the initial mesh, as in the release; or 'combinatorial'
    lr_decay: float = 0.9
    lr_decay_every: int = 500
    grad_clip: float = 20.0  # max gradient norm on u
    seed: int = 201
    # Baseline, not the method: weight W of W * sum_i |(L (v - v0))_i|^2 added to the loss, L the
    # Laplacian above, v0 the initial grid (vdm_mitsuba.regularize); meant with lam = 0. 0 = off.
    laplacian_reg: float = 0.0

    def __post_init__(self):
        _require(isinstance(self.iterations, int) and self.iterations >= 1, "iterations", self.iterations,
                 "at least 1")
        _require(self.lr > 0, "lr", self.lr, "a positive learning rate")
        _require(self.lam >= 0, "lambda", self.lam, "a non-negative number")
        _require(self.laplacian in LAPLACIANS, "laplacian", self.laplacian, " or ".join(LAPLACIANS))
        _require(0 < self.lr_decay <= 1, "lr_decay", self.lr_decay, "a factor in (0, 1]")
        _require(self.lr_decay_every >= 1, "lr_decay_every", self.lr_decay_every, "at least 1")
        _require(self.grad_clip > 0, "grad_clip", self.grad_clip, "a positive norm")
        _require(self.laplacian_reg >= 0, "laplacian_reg", self.laplacian_reg, "a non-negative weight")


@dataclass(frozen=True)
class FitConfig:
    """What ``fit`` matches: the target's normal maps, its surface (nearest points), or both."""

    target: str = ""
    match: str = "both"  # 'normals', 'surface' or 'both'
    surface_weight: float = 1.0

    def __post_init__(self):
        _require(self.match in ("normals", "surface", "both"), "match", self.match, "normals, surface or both")
        _require(self.surface_weight >= 0, "surface_weight", self.surface_weight, "a non-negative weight")


GUIDANCE_NAMES = ("se-sds", "sds", "csd")
# The UNet's and VAE's number format. fp32, as the authors' release runs them (sd.py loads the
# model without a dtype): with CFG 100 the difference of two noise predictions is amplified a
# hundredfold, and the VAE's backward has no loss scaling. bf16 about halves the CPU's guidance
# time (measured) and fp16 CUDA's, at coarser noise predictions and a risk of non-finite steps.
PRECISIONS = ("fp32", "bf16", "fp16")
DEFAULT_MODEL = "stabilityai/stable-diffusion-2-1-base"  # the model the authors use
# Text2VDM's release wraps every prompt like this; the negative prompt is its unconditional.
TEMPLATE = ("a DSLR normal map of a {prompt}, 3d model, best quality, high quality, "
            "extremely detailed, good geometry")
NEGATIVE_PROMPT = "worst quality, low quality, bad geometry"


@dataclass(frozen=True)
class GuidanceConfig:
    """Text guidance (paper section 3.3; template and negative prompt from the release).

    The prompt, model and scale are checked in depth when the guidance is built
    (vdm_mitsuba.guidance.make_guidance); here only what needs no model.
    """

    prompt: str = ""
    name: str = "se-sds"  # 'se-sds' (Compel-weighted, the paper's), 'sds' or 'csd'
    model: str = DEFAULT_MODEL  # hub id or local diffusers folder
    cfg_scale: float = 100.0
    use_template: bool = True
    negative_prompt: str = NEGATIVE_PROMPT
    precision: str = "fp32"  # one of PRECISIONS

    def __post_init__(self):
        _require(bool(self.prompt.strip()), "prompt", self.prompt, "a non-empty text")
        _require(self.name in GUIDANCE_NAMES, "guidance", self.name, " or ".join(GUIDANCE_NAMES))
        _require(self.precision in PRECISIONS, "precision", self.precision, " or ".join(PRECISIONS))


@dataclass(frozen=True)
class RunConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    fit: FitConfig | None = None
    guidance: GuidanceConfig | None = None

    def __post_init__(self):
        if self.guidance is not None and self.render.device == "cpu":
            _require(self.guidance.precision != "fp16", "precision", "fp16",
                     "bf16 or fp32 on the CPU (fp16 is for --device cuda)")

    def to_dict(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def differences(self, other: "RunConfig") -> list[tuple[str, object, object]]:
        """('section.field', other's value, this one's) for each field this config sets otherwise."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [(f"{section}.{key}", theirs.get(section, {}).get(key), value)
                for section in mine for key, value in mine[section].items()
                if theirs.get(section, {}).get(key) != value]

    def to_toml(self, result: dict | None = None) -> str:
        """The config as TOML; ``result`` (what the run reported, e.g. its skipped steps) goes in a
        ``[result]`` table, which ``from_dict`` reads past."""
        lines = []
        for section, values in {**self.to_dict(), **({"result": result} if result else {})}.items():
            lines.append(f"[{section}]")
            lines += [f"{key} = {_toml_value(value)}" for key, value in values.items()]
            lines.append("")
        return "\n".join(lines)

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> "RunConfig":
        sections = {"grid": GridConfig, "render": RenderConfig, "optim": OptimConfig, "fit": FitConfig,
                    "guidance": GuidanceConfig}
        data = {name: values for name, values in data.items() if name != "result"}  # a record, not config
        unknown = set(data) - set(sections)
        if unknown:
            raise InputError(f"{source}: unknown section(s) {', '.join(sorted(unknown))}; expected {', '.join(sections)}")
        built = {}
        for name, values in data.items():
            known = {f.name for f in dataclasses.fields(sections[name])}
            bad = set(values) - known
            if bad:
                raise InputError(f"{source}: unknown field(s) {', '.join(f'{name}.{b}' for b in sorted(bad))}")
            if not isinstance(values, dict):
                raise InputError(f"{source}: [{name}] must be a table of fields")
            try:
                built[name] = sections[name](**values)
            except TypeError as err:
                raise InputError(f"{source}: [{name}]: {err}") from None
        return cls(**built)

    @classmethod
    def load(cls, path) -> "RunConfig":
        path = Path(path)
        try:
            return cls.from_dict(tomllib.loads(path.read_text()), str(path))
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise InputError(f"{path}: expected a readable TOML config ({err})") from None


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'
