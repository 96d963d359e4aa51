"""Typed, frozen configs per stage, composed into one run config.

The CLI, the Python API and config files fill the same fields; each config validates itself
where it is built and names the field and the value when one is wrong. ``RunConfig.to_toml``
is written beside every result so a brush can be reproduced.

A field made with ``option`` is also a run option: the CLI flag ``option.flag`` and the API
keyword ``vm.generate(..., render_res=256)``; ``run_options`` lists them per command, so
neither the CLI nor the API lists them again. A bad value is an InputError naming the keyword
(``render_res = 8: expected ...``), or the file and its field when a TOML file gave it.
"""
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import tomli_w

from .axes import FILE_UP, INIT_PRESETS, MESH_FRAMES, UP_AXES
from .backend import DEVICES
from .diffusion import DEFAULT_MODEL, GUIDANCE_NAMES, MAX_CFG_SCALE, NEGATIVE_PROMPT, PRECISIONS
from .errors import InputError
from .naming import config_prompt
from .stamp import VIEWS, square_axes, view_vectors
from .vdm import MIN_RESOLUTION
from .wording import Words, setting

LAPLACIANS = ("cotangent", "combinatorial")
# The paper's --mask-ratio presets (section 3.1): the mask holds for half the run for surface
# details, throughout for geometric structures.
MASK_RATIOS = {"surface details": 0.5, "geometric structures": 1.0}
# The normal maps' space (vdm_mitsuba.render): the release's first-view clip space, each view's
# camera frame, or brush (world) space.
NORMAL_SPACES = ("release", "camera", "world")


@dataclass
class Option:
    """A run option's one definition, which the field's check, the CLI, the studio's forms and the
    add-on all read: CLI ``flag``, API keyword ``flag`` with dashes as underscores (``--lambda`` ->
    ``lam``), ``label`` its name for people (a form's field), ``help``, ``choices``, ``invert`` (a
    switch that sets the field to False), ``limits`` (lowest, highest; None: no limit) and
    ``open`` (whether each limit itself is refused)."""

    flag: str
    label: str
    help: str
    choices: tuple | None = None
    invert: bool = False
    limits: tuple = (None, None)
    open: tuple = (False, False)

    def within(self, value) -> bool:
        """Whether ``value`` lies within the limits."""
        (low, high), (low_open, high_open) = self.limits, self.open
        return ((low is None or (value > low if low_open else value >= low))
                and (high is None or (value < high if high_open else value <= high)))


def option(default, flag: str, label: str, help: str, choices: tuple = None, invert: bool = False,
           limits: tuple = (None, None), open: tuple = (False, False)):
    """A config field that is also a run option (``Option``)."""
    return field(default=default, metadata={"option": Option(flag, label, help, choices, invert, limits, open)})


def option_of(section: str, name: str) -> Option | None:
    """The Option of field ``name`` of config section ``section``, or None for a plain field."""
    return {f.name: f.metadata.get("option") for f in dataclasses.fields(SECTIONS[section])}[name]


def _check_option(config, section: str, name: str, expected: str) -> None:
    """Field ``name`` of ``config`` checked against its Option: its type (an integer, a finite
    number, a text), its limits and its choices. ``expected`` may name the limits as {low} and {high}."""
    spec, value = option_of(section, name), getattr(config, name)
    kind = {f.name: f.type for f in dataclasses.fields(config)}[name]
    ok = (isinstance(value, int) and not isinstance(value, bool) if kind is int else _number(value)
          if kind is float else isinstance(value, kind))
    ok = ok and (spec.choices is None or value in spec.choices)
    ok = ok and (kind not in (int, float) or spec.within(value))
    low, high = spec.limits
    _require(ok, section, name, value, expected.format(low=low, high=high))


def flag_keyword(flag: str) -> str:
    """The API keyword of CLI ``flag``: dashes as underscores, ``--lambda`` -> ``lam`` (a Python word)."""
    return "lam" if flag == "--lambda" else flag[2:].replace("-", "_")


class FieldError(InputError):
    """A config field's bad value, named by its API keyword (``render_res = 8: expected ...``);
    ``in_file`` words it for a TOML file, where the field has its own name (``[render] resolution``)."""

    def __init__(self, section: str, name: str, value, expected: str):
        spec = option_of(section, name)
        keyword = name if spec is None else flag_keyword(spec.flag)
        super().__init__(Words(setting(keyword, value), ": expected ", expected), expected=expected)
        self.section, self.field = section, name

    def in_file(self, source: str) -> InputError:
        """As the file ``source`` names the field; the keyword and value stay the error's fields."""
        return InputError(f"{source}: [{self.section}] {self.field} = {self.value!r}: expected {self.expected}",
                          self.keyword, value=self.value, expected=self.expected)


def _require(ok: bool, section: str, name: str, value, expected: str):
    if not ok:
        raise FieldError(section, name, value, expected)


def check_device_precision(device: str, precision: str | None = None) -> None:
    """The device and precision rules, for a run's config and a loaded guide alike: one of DEVICES,
    one of PRECISIONS, no fp16 on the CPU, fp32 alone on MPS."""
    _require(device in DEVICES, "render", "device", device, " or ".join(f"'{d}'" for d in DEVICES))
    if precision is not None:
        _require(precision in PRECISIONS, "guidance", "precision", precision, " or ".join(PRECISIONS))
        _require(not (device == "cpu" and precision == "fp16"), "guidance", "precision", precision,
                 "bf16 or fp32 on the CPU (fp16 is for the cuda device)")
        # MPS's half precision has crashed and given NaNs or noise with SD 2.x (SPEC section 8)
        _require(not (device == "mps" and precision != "fp32"), "guidance", "precision", precision,
                 "fp32 on the mps device (its half precision has given NaNs with Stable Diffusion 2.x)")


@dataclass(frozen=True)
class GridConfig:
    """The VDM grid: resolution (pixels = vertices per side), initial shape and region mask."""

    resolution: int = option(512, "--resolution", "Brush size (px)", "VDM pixels per side",
                             limits=(MIN_RESOLUTION, None))
    init: str = option("zero", "--init", "Start from", "initial shape: zero, spike, or an EXR VDM / PNG shape map")
    init_axes: str = option("blender", "--init-axes", "Its channels", "channels of an --init file: blender "
                            "(R = X, G = Y, B = normal) or text2vdm (the authors' shape maps and EXRs)",
                            INIT_PRESETS)
    mask: str = option("", "--mask", "Region mask", "grey PNG region mask, white = free to move (square)")
    mask_ratio: float = option(1.0, "--mask-ratio", "Mask ratio", "fraction of the iterations during which the "
                               "mask holds (0.5 for surface details, 1 for geometric structures)", limits=(0, 1))

    def __post_init__(self):
        _check_option(self, "grid", "resolution", "an integer of at least {low}")
        _require(isinstance(self.init, str), "grid", "init", self.init, "zero, spike or a file path")
        _check_option(self, "grid", "init_axes", " or ".join(INIT_PRESETS))
        _require(isinstance(self.mask, str), "grid", "mask", self.mask, "a PNG path or '' for none")
        _check_option(self, "grid", "mask_ratio", "a fraction in [{low}, {high}]")


@dataclass(frozen=True)
class RenderConfig:
    """Cameras and normal maps per iteration (paper section 4; radius and fov from the release)."""

    resolution: int = option(512, "--render-res", "Render size (px)", "normal-map pixels per side",
                             limits=(MIN_RESOLUTION, None))
    views: int = option(4, "--views", "Views per step", "cameras per iteration", limits=(1, None))
    fov: float = 45.0  # degrees
    radius: float = 2.8  # brush radii from the centre
    # Degrees above the brush plane; the release's sample_view_obj (the paper's text says 0 to 60).
    # Below 0 looks under overhangs past the plane's edge: for fit only, generate's guidance
    # expects views from above.
    elevation_min: float = option(10.0, "--elevation-min", "Lowest camera (degrees)", "lowest camera elevation, "
                                  "degrees (negative: from below the plane, fit only)", limits=(-90, 90),
                                  open=(True, True))
    elevation_max: float = option(60.0, "--elevation-max", "Highest camera (degrees)", "highest camera elevation, "
                                  "degrees", limits=(-90, 90), open=(True, True))
    device: str = option("cpu", "--device", "Device", "cpu (Mitsuba llvm), cuda (Mitsuba cuda) or mps (Stable "
                         "Diffusion on Apple's GPU, Mitsuba llvm)", DEVICES)
    normal_space: str = option("release", "--normal-space", "Normal maps", "normal maps: release (the authors' "
                               "first-view clip space), camera (each view's) or world", NORMAL_SPACES)

    def __post_init__(self):
        _check_option(self, "render", "resolution", "an integer of at least {low}")
        _check_option(self, "render", "views", "at least {low}")
        _require(_number(self.fov) and 0 < self.fov < 180, "render", "fov", self.fov, "degrees in (0, 180)")
        _require(_number(self.radius) and self.radius > 1.5, "render", "radius", self.radius,
                 "more than 1.5 brush radii (outside the brush)")
        for name in ("elevation_min", "elevation_max"):
            _check_option(self, "render", name, "degrees in ({low}, {high})")
        _require(self.elevation_min <= self.elevation_max, "render", "elevation_max", self.elevation_max,
                 f"at least elevation_min ({self.elevation_min})")
        check_device_precision(self.device)
        _check_option(self, "render", "normal_space", " or ".join(NORMAL_SPACES))

    @property
    def elevation(self) -> tuple[float, float]:
        return math.radians(self.elevation_min), math.radians(self.elevation_max)


@dataclass(frozen=True)
class OptimConfig:
    """Sobolev-preconditioned uniform Adam (authors' release: lr 0.005, x0.9 / 500, clip 20, seed 201)."""

    iterations: int = option(10000, "--iterations", "Iterations", "optimisation steps", limits=(1, None))
    lr: float = option(0.005, "--lr", "Learning rate", "learning rate on u", limits=(0, None), open=(True, False))
    lam: float = option(15.0, "--lambda", "Smoothness (Sobolev lambda)", "Sobolev lambda of (I + lambda L)",
                        limits=(0, None))
    laplacian: str = option("cotangent", "--laplacian", "Laplacian", "of the initial mesh, as in the release; or "
                            "combinatorial", LAPLACIANS)
    lr_decay: float = 0.9
    lr_decay_every: int = 500
    grad_clip: float = 20.0  # max gradient norm on u
    seed: int = option(201, "--seed", "Seed", "random seed (the authors')")
    # Baseline, not the method: weight W of W * sum_i |(L (v - v0))_i|^2 added to the loss, L the
    # Laplacian above, v0 the initial grid (vdm_mitsuba.regularize); meant with lam = 0. 0 = off.
    laplacian_reg: float = option(0.0, "--laplacian-reg", "Laplacian penalty (baseline)", "add W * sum "
                                  "|L (v - v0)|^2 to the loss: the regularised baseline, with --lambda 0 (0 = off)",
                                  limits=(0, None))
    coarse_resolution: int = option(0, "--coarse-res", "Start coarse from (px; 0 = off)", "coarse to fine: start "
                                    "on --resolution halved as often as it stays at least this, doubling it level "
                                    "by level (0 = off)", limits=(0, None))
    final_share: float = option(0.5, "--final-share", "Share at full size", "with --coarse-res, the fraction of the "
                                "iterations run at the final resolution (the coarser levels share the rest)",
                                limits=(0, 1), open=(True, False))

    def __post_init__(self):
        _check_option(self, "optim", "iterations", "at least {low}")
        _check_option(self, "optim", "lr", "a positive learning rate")
        _check_option(self, "optim", "lam", "a non-negative number")
        _check_option(self, "optim", "laplacian", " or ".join(LAPLACIANS))
        _require(_number(self.lr_decay) and 0 < self.lr_decay <= 1, "optim", "lr_decay", self.lr_decay,
                 "a factor in (0, 1]")
        _require(isinstance(self.lr_decay_every, int) and self.lr_decay_every >= 1, "optim", "lr_decay_every",
                 self.lr_decay_every, "at least 1")
        _require(_number(self.grad_clip) and self.grad_clip > 0, "optim", "grad_clip", self.grad_clip,
                 "a positive norm")
        _require(isinstance(self.coarse_resolution, int) and (self.coarse_resolution == 0
                 or self.coarse_resolution >= MIN_RESOLUTION), "optim", "coarse_resolution", self.coarse_resolution,
                 f"0 (off) or a grid resolution of at least {MIN_RESOLUTION}")
        _check_option(self, "optim", "final_share", "a fraction in ({low}, {high}]")
        _check_option(self, "optim", "seed", "an integer")
        _check_option(self, "optim", "laplacian_reg", "a non-negative weight")


MATCHES = ("normals", "surface", "both")
FIT_METHODS = ("auto", "bake", "parameterise", "optimise")


@dataclass(frozen=True)
class FitConfig:
    """How ``fit`` recovers the target: an exact bake of a mesh's UVs, or an optimisation that
    matches the target's normal maps, its surface (nearest points), or both.

    method: 'bake' (the mesh's UVs), 'parameterise' (a computed map), 'optimise', or 'auto' (the
    first of them the mesh allows); a finished run's config records the one it used, as it
    records the up axis read from a mesh (vdm_mitsuba.fitting.frame).
    """

    target: str = ""
    match: str = option("both", "--match", "Match", "match the target's normal maps, its surface, or both",
                        MATCHES)
    surface_weight: float = 1.0
    method: str = option("auto", "--method", "Route", "bake (exact, from the mesh's UVs), parameterise (exact, "
                         "through a computed map of a sculpted plane), optimise, or auto: the first the mesh allows",
                         FIT_METHODS)
    surface_samples: int = option(0, "--surface-samples", "Surface samples (0 = all)", "grid vertices and target "
                                  "points the surface term draws per iteration, each way (0 = all)", limits=(0, None))
    mesh_frame: str = option("auto", "--mesh-frame", "Mesh frame", "a mesh's frame: auto (up axis, centre and size "
                             "read from its boundary ring) or brush (as it is: base on z = 0, +Z up, 1 unit = 1 "
                             "radius)", MESH_FRAMES)
    up_axis: str = option("auto", "--up-axis", "Up axis", "a mesh's up axis (auto: read from its boundary ring; "
                          "with --mesh-frame brush the mesh is only turned)", UP_AXES)

    def __post_init__(self):
        _require(isinstance(self.target, str), "fit", "target", self.target, "a file path")
        _check_option(self, "fit", "method", " or ".join(FIT_METHODS))
        _check_option(self, "fit", "match", "normals, surface or both")
        _require(_number(self.surface_weight) and self.surface_weight >= 0, "fit", "surface_weight",
                 self.surface_weight, "a non-negative weight")
        _check_option(self, "fit", "surface_samples", "0 (all) or a positive count")
        _check_option(self, "fit", "mesh_frame", " or ".join(MESH_FRAMES))
        _check_option(self, "fit", "up_axis", " or ".join(UP_AXES))


def _view(text) -> bool:
    try:
        return isinstance(text, str) and (view_vectors(text) is None or square_axes(*view_vectors(text)))
    except ValueError:
        return False


# pick's and harvest's --up-axis: a sculpt's file kind gives it (axes.FILE_UP)
VIEW_UP_HELP = (f"the file's up axis, so that the views mean what they mean in Blender (auto: {FILE_UP['.obj']} "
                f"for OBJ, {FILE_UP['.ply']} for PLY)")


@dataclass(frozen=True)
class PickConfig:
    """``pick``: the brush that, stamped with the same centre, radius, view and angle on the host
    at rest, gives back the sculpt (vdm_mitsuba.fitting.pick).

    mesh: the sculpt (PLY or OBJ).  at: (3,) the dab's centre, mesh units, on or near the surface.
    radius: mesh units.  view: 'auto' (the numpad view looking most directly at the region), a
    name of vdm_mitsuba.stamp.VIEWS, or 'RX,RY,RZ,UX,UY,UZ' (screen right and up in the file's
    coordinates).  angle: degrees, as stamp's.  base: the mesh at rest (same vertices), or '' to
    estimate the host.  faces: a file of the region's face indices (one a line, or .npy), or ''
    for the region the radius bounds.  up_axis: the file's up axis, for the views (auto: Y for
    OBJ, as Blender's, ZBrush's and 3D-Coat's exporters write it, Z for PLY).
    """

    mesh: str = ""
    at: tuple = option(None, "--at", "Centre (mesh units)", "the brush centre X Y Z, on or near the surface, "
                              "mesh units")
    radius: float = option(None, "--radius", "Radius (mesh units)", "brush radius, mesh units",
                           limits=(0, None), open=(True, False))
    view: str = option("auto", "--view", "View", "the Blender view the brush is picked in: auto (the numpad view "
                       f"looking most directly at the region), {', '.join(VIEWS)}, or RX,RY,RZ,UX,UY,UZ (screen "
                       "right and up in the file's coordinates)")
    angle: float = option(0.0, "--angle", "Angle (degrees)", "brush rotation in degrees, counter-clockwise on "
                          "screen, as stamp's")
    base: str = option("", "--base", "Mesh at rest", "the mesh before the detail (same vertices: an earlier save, a "
                       "lower multires level); without it the host at rest is estimated")
    faces: str = option("", "--faces", "Region faces", "the region as the file's face indices (one a line, or .npy); "
                        "without it, the piece of surface the radius bounds")
    resolution: int = option(512, "--resolution", "Brush size (px)", "VDM pixels per side",
                             limits=(MIN_RESOLUTION, None))
    up_axis: str = option("auto", "--up-axis", "Up axis", VIEW_UP_HELP, UP_AXES)

    def __post_init__(self):
        _require(isinstance(self.mesh, str), "pick", "mesh", self.mesh, "a file path")
        at = self.at
        _require(isinstance(at, (list, tuple)) and len(at) == 3 and all(_number(c) for c in at), "pick", "at", at,
                 "a point X Y Z on or near the surface, mesh units")
        object.__setattr__(self, "at", tuple(float(c) for c in at))  # TOML gives a list
        _check_option(self, "pick", "radius", "a positive radius in mesh units")
        _require(_view(self.view), "pick", "view", self.view,
                 f"auto, {', '.join(VIEWS)} or RX,RY,RZ,UX,UY,UZ (two square unit vectors)")
        _require(_number(self.angle), "pick", "angle", self.angle, "degrees")
        _require(isinstance(self.base, str), "pick", "base", self.base, "a mesh path or '' for none")
        _require(isinstance(self.faces, str), "pick", "faces", self.faces, "a file path or '' for none")
        _check_option(self, "pick", "resolution", "an integer of at least {low}")
        _check_option(self, "pick", "up_axis", " or ".join(UP_AXES))


@dataclass(frozen=True)
class HarvestConfig:
    """``harvest``: every detail of a sculpt picked as a brush (vdm_mitsuba.fitting.harvest).

    mesh: the sculpt (PLY or OBJ).  base: the mesh at rest (same vertices), or '' to estimate the
    host.  min_radius, max_radius: mesh units, the details' brush radii kept (0: no least; 0: a
    quarter of the mesh's bounding diagonal, the scale the host is estimated at without the
    base).  resolution: VDM pixels per side of each brush.  up_axis: as pick's.
    """

    mesh: str = ""
    base: str = option("", "--base", "Mesh at rest", "the mesh before the details (same vertices); without it the "
                       "host at rest is estimated at the --max-radius scale")
    min_radius: float = option(0.0, "--min-radius", "Least radius (mesh units)", "details whose brush radius is "
                               "smaller are left out (default 0: none)", limits=(0, None))
    max_radius: float = option(0.0, "--max-radius", "Largest radius (mesh units)", "details whose brush radius is "
                               "larger are left out, and the host is estimated at this scale (default 0: a quarter "
                               "of the mesh's bounding diagonal)", limits=(0, None))
    resolution: int = option(512, "--resolution", "Brush size (px)", "VDM pixels per side of each brush",
                             limits=(MIN_RESOLUTION, None))
    up_axis: str = option("auto", "--up-axis", "Up axis", VIEW_UP_HELP, UP_AXES)

    def __post_init__(self):
        _require(isinstance(self.mesh, str), "harvest", "mesh", self.mesh, "a file path")
        _require(isinstance(self.base, str), "harvest", "base", self.base, "a mesh path or '' for none")
        for name in ("min_radius", "max_radius"):
            _check_option(self, "harvest", name, "a radius of {low} or more, mesh units")
        if self.max_radius and self.min_radius > self.max_radius:
            raise FieldError("harvest", "min_radius", self.min_radius, f"at most --max-radius {self.max_radius:g}")
        _check_option(self, "harvest", "resolution", "an integer of at least {low}")
        _check_option(self, "harvest", "up_axis", " or ".join(UP_AXES))


@dataclass(frozen=True)
class GuidanceConfig:
    """Text guidance (paper section 3.3; template and negative prompt from the release).

    The prompt, model and scale are checked in depth when the guidance is built
    (vdm_mitsuba.guidance.make_guidance); here only what needs no model.
    """

    prompt: str = ""
    name: str = option("se-sds", "--guidance", "Guidance", "se-sds (Compel-weighted, the paper's), sds or csd",
                       GUIDANCE_NAMES)
    model: str = option(DEFAULT_MODEL, "--model", "Diffusion model", "Stable Diffusion hub id or local diffusers "
                        "folder")
    cfg_scale: float = option(100.0, "--cfg-scale", "Guidance scale (CFG)", "classifier-free guidance scale",
                              limits=(0, MAX_CFG_SCALE), open=(True, False))
    use_template: bool = option(True, "--no-template", "Prompt as written (no template)", "use the prompt as "
                                "given, without the authors' 'a DSLR normal map of a ...' template", invert=True)
    negative_prompt: str = option(NEGATIVE_PROMPT, "--negative-prompt", "Negative prompt", "unconditional prompt")
    precision: str = option("fp32", "--precision", "Precision", "UNet/VAE numbers: fp32 (as the authors run), "
                            "bf16 (about halves CPU time) or fp16 (CUDA)", PRECISIONS)

    def __post_init__(self):
        _require(isinstance(self.prompt, str) and bool(self.prompt.strip()), "guidance", "prompt", self.prompt,
                 "a non-empty text")
        _check_option(self, "guidance", "name", " or ".join(GUIDANCE_NAMES))
        _require(isinstance(self.model, str) and bool(self.model), "guidance", "model", self.model,
                 "a hub id or a diffusers folder")
        _require(_number(self.cfg_scale), "guidance", "cfg_scale", self.cfg_scale, "a number")
        _require(isinstance(self.use_template, bool), "guidance", "use_template", self.use_template,
                 "true or false")
        _require(isinstance(self.negative_prompt, str), "guidance", "negative_prompt", self.negative_prompt, "a text")
        _check_option(self, "guidance", "precision", " or ".join(PRECISIONS))


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


SECTIONS = {"grid": GridConfig, "render": RenderConfig, "optim": OptimConfig, "fit": FitConfig,
            "guidance": GuidanceConfig, "pick": PickConfig, "harvest": HarvestConfig}


@dataclass(frozen=True)
class RunConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    fit: FitConfig | None = None
    guidance: GuidanceConfig | None = None
    pick: PickConfig | None = None
    harvest: HarvestConfig | None = None

    def __post_init__(self):
        if self.guidance is not None:  # the guidance's views are of a brush seen from above
            low = COMMANDS["generate"].limits["render"]["elevation_min"][0]
            _require(self.render.elevation_min >= low, "render", "elevation_min", self.render.elevation_min,
                     f"at least {low} degrees for generate (below the plane is for fit)")
            check_device_precision(self.render.device, self.guidance.precision)

    def to_dict(self) -> dict:
        """The sections set, as dicts; a pick's or a harvest's its own alone (it renders and optimises nothing)."""
        alone = [name for name, command in COMMANDS.items() if command.sections == (name,)
                 and getattr(self, name) is not None]
        sections = alone or tuple(SECTIONS)
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None and k in sections}

    def differences(self, other: "RunConfig") -> list[tuple[str, object, object]]:
        """('section.field', other's value, this one's) for each field this config sets otherwise."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [(f"{section}.{key}", theirs.get(section, {}).get(key), value)
                for section in mine for key, value in mine[section].items()
                if theirs.get(section, {}).get(key) != value]

    def to_toml(self, result: dict | None = None) -> str:
        """The config as TOML; ``result`` (what the run reported, e.g. its skipped steps) goes in a
        ``[result]`` table, which ``from_dict`` reads past."""
        return tomli_w.dumps({**self.to_dict(), **({"result": result} if result else {})})

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> "RunConfig":
        """The config of ``data`` (TOML's sections as dicts); a bad field is named as ``source``'s."""
        try:
            return cls._build(data, source)
        except FieldError as err:
            raise err.in_file(source) from None

    @classmethod
    def _build(cls, data: dict, source: str) -> "RunConfig":
        """``from_dict``, a bad value raised as the FieldError naming its keyword."""
        data = {name: values for name, values in data.items() if name != "result"}  # a record, not config
        unknown = set(data) - set(SECTIONS)
        if unknown:
            raise InputError(f"{source}: unknown section(s) {', '.join(sorted(unknown))}; "
                             f"expected {', '.join(SECTIONS)}")
        built = {}
        for name, values in data.items():
            if not isinstance(values, dict):
                raise InputError(f"{source}: {name} = {values!r}: expected a [{name}] table of fields")
            known = {f.name for f in dataclasses.fields(SECTIONS[name])}
            bad = set(values) - known
            if bad:
                raise InputError(f"{source}: unknown field(s) {', '.join(f'{name}.{b}' for b in sorted(bad))}")
            built[name] = SECTIONS[name](**values)
        return cls(**built)

    @classmethod
    def load(cls, path) -> "RunConfig":
        return cls.from_dict(read_toml(path), str(path))


def read_toml(path) -> dict:
    """The tables of TOML file ``path``; one that cannot be read is an InputError saying why."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise InputError(f"{path}: expected a readable TOML run config ({err})") from None


def brush_prompt(path) -> str | None:
    """The prompt in the config beside brush ``path`` (BRUSH.toml's [guidance] prompt), if any;
    a config that cannot be read is an InputError."""
    return config_prompt(path, read_toml)


def recorded_threads(config, source: str | None = None) -> int | None:
    """The torch thread count a finished run recorded in its TOML's [result] (a path or a dict of
    its tables, named ``source`` in a message; None for a RunConfig or a TOML without one), so a
    run of that TOML uses it again."""
    if config is None or isinstance(config, RunConfig):
        return None
    data = config if isinstance(config, dict) else read_toml(config)
    source = source or (str(config) if isinstance(config, (str, Path)) else "config")
    threads = data.get("result", {}).get("threads") if isinstance(data.get("result"), dict) else None
    if threads is not None and not (isinstance(threads, int) and not isinstance(threads, bool) and threads >= 1):
        raise InputError(f"{source}: [result] threads = {threads!r}: expected a positive thread count")
    return threads


# --- run options: the fields of fit, generate and pick that a flag or a keyword sets ---

class Command(NamedTuple):
    """What a command's run config holds: the RunConfig ``sections`` its runs read, the (section,
    field) its positional input fills, and its own ``defaults`` and ``limits`` over the fields'
    (``{section: {field: value}}``). vdm_mitsuba.jobs.stages adds each command's check and run."""

    sections: tuple
    input: tuple
    defaults: dict
    limits: dict


# fit converges in hundreds of steps on coarser renders, compared with the target's in brush-space
# face normals; lambda 7.5 is the preconditioner it was tuned with (docs/fit.md). generate keeps the paper's.
COMMANDS = {
    "generate": Command(("grid", "render", "optim", "guidance"), ("guidance", "prompt"), {},
                        # the guidance sees the brush from above (RunConfig's check); fit may look from below
                        {"render": {"elevation_min": (0, 89), "elevation_max": (0, 89)}}),
    "fit": Command(("grid", "render", "optim", "fit"), ("fit", "target"),
                   {"optim": {"iterations": 400, "lr": 0.03, "lam": 7.5, "coarse_resolution": 32, "final_share": 0.1},
                    "render": {"resolution": 256, "normal_space": "world", "elevation_min": -10.0},
                    "fit": {"surface_samples": 16384}}, {}),
    "pick": Command(("pick",), ("pick", "mesh"), {}, {}),
    "harvest": Command(("harvest",), ("harvest", "mesh"), {}, {}),
}


class RunOption(NamedTuple):
    """One run option: ``--flag`` on the command line, ``keyword`` in the API, ``section.field`` in TOML."""

    keyword: str
    flag: str
    section: str
    field: str
    type: type
    default: object  # the command's default
    label: str  # for people, as a form names it
    help: str
    choices: tuple | None
    invert: bool  # a switch: given, it sets the field to False
    limits: tuple  # (lowest, highest) value the command accepts; None for no limit
    open: tuple = (False, False)  # whether each limit itself is refused

    def parse(self, text: str):
        """The keyword's value written as ``text`` (a prompt file's override, a form's field, a
        flag): true/false for a switch, else the field's type; an InputError naming the keyword."""
        text = text.strip()
        if self.invert or self.type is bool:
            if text.lower() not in ("true", "false"):
                raise InputError.bad_value(self.keyword, text, "true or false")
            return text.lower() == "true"
        try:
            return self.type(text)
        except ValueError:
            raise InputError.bad_value(self.keyword, text, "an integer" if self.type is int else "a number") from None


SNAPSHOT_EVERY = {"fit": 0, "generate": 500}  # each command's iterations between snapshots and checkpoints


class FolderOption(NamedTuple):
    """An option of the run folder beside the run options (vdm_mitsuba.runs.folder.RunFolder checks it): its
    CLI flag, its label and help for a form, and its (lowest, highest) value (None: no limit)."""

    flag: str
    label: str
    help: str
    limits: tuple


FOLDER_OPTIONS = {
    "snapshot_every": FolderOption("--snapshot-every", "Snapshot every (iterations)", "iterations between snapshots "
                                   "and checkpoints (0: none)", (0, None)),
    "half": FolderOption("--half", "Half-float EXR", "write a half-float EXR", (None, None)),
}


def run_options(command: str) -> list[RunOption]:
    """The options of ``fit``, ``generate`` or ``pick``, with that command's defaults."""
    options = []
    for section in COMMANDS[command].sections:
        for f in dataclasses.fields(SECTIONS[section]):
            spec = f.metadata.get("option")
            if spec is None:
                continue
            default = COMMANDS[command].defaults.get(section, {}).get(f.name, f.default)
            limits = COMMANDS[command].limits.get(section, {}).get(f.name)  # the command's own, closed
            limits, open_ = (spec.limits, spec.open) if limits is None else (limits, (False, False))
            options.append(RunOption(flag_keyword(spec.flag), spec.flag, section, f.name, f.type, default, spec.label,
                                     spec.help, spec.choices, spec.invert, limits, open_))
    return options


def resolve_config(command: str, positional: str, config=None, source: str | None = None, **given) -> RunConfig:
    """The RunConfig of a ``fit`` (positional = target), ``generate`` (positional = prompt) or
    ``pick`` (positional = the sculpt) run.

    Lowest first: the dataclass defaults, the command's defaults, ``config`` (a TOML path, a dict
    or a RunConfig, the same fields as the OUT.toml a run writes), then ``given`` run options by
    keyword (see ``run_options``); an unknown keyword is a TypeError naming it. ``source``: what
    a message calls ``config`` (default: its path, or "config").
    """
    options = {option.keyword: option for option in run_options(command)}
    unknown = sorted(set(given) - set(options))
    if unknown:
        raise TypeError(f"{command}() got unexpected keyword argument(s) {', '.join(map(repr, unknown))}")
    data = {section: dict(values) for section, values in COMMANDS[command].defaults.items()}
    from_config = set()
    if config is None:
        source = "options"
    else:
        source = source or (str(config) if isinstance(config, (str, Path)) else "config")
        loaded = config.to_dict() if isinstance(config, RunConfig) else config if isinstance(config, dict) \
            else read_toml(config)
        for section, values in loaded.items():
            if not isinstance(values, dict):
                raise InputError(f"{source}: {section} = {values!r}: expected a [{section}] table of fields")
            data.setdefault(section, {}).update(values)
            from_config.update((section, name) for name in values)
    for keyword, value in given.items():
        option = options[keyword]
        data.setdefault(option.section, {})[option.field] = (not value) if option.invert else value
        from_config.discard((option.section, option.field))
    section, key = COMMANDS[command].input
    if positional is not None:
        data.setdefault(section, {})[key] = str(positional)
        from_config.discard((section, key))
    data.setdefault(section, {})
    try:
        return RunConfig._build(data, source)
    except FieldError as err:  # named as the caller gave it: by its keyword, or as the file's field
        raise (err.in_file(source) if (err.section, err.field) in from_config else err) from None
