"""The add-on's settings: its preferences, the generate options (one definition for the Brush
from Text operator and the panel's fields, made from the run options that built.json carries:
the labels, defaults, limits and choices of ``vdm-mitsuba generate``, and its snapshot
interval), fit's resolution (Brush from Sculpt's), and the flags they become on the command line."""
import sys

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .runs import BUILT, BUILT_JSON
from .weights import check_prompt

# The channel presets an EXR is read in (export's --in-axes, built.json's), with their names here.
AXES_NAMES = {"blender": ("Blender", "R = brush X, G = Y, B = normal (Blender's VDM Brush Baker)"),
              "text2vdm": ("Text2VDM release", "the authors' released EXRs (normal in G)"),
              "3dcoat": ("3D-Coat", "3D-Coat's 32-bit EXRs (Blender's axes)")}
AXES = [(preset, *AXES_NAMES.get(preset, (preset, preset))) for preset in (BUILT or {}).get("in_axes", ())]
# The paper's mask-ratio presets (vdm_mitsuba.config.MASK_RATIOS, carried by built.json)
MASK_RATIOS = [(f"{ratio:g}", f"{name.capitalize()} ({ratio:g})",
                f"the mask holds for {'all' if ratio == 1 else f'{ratio:.0%} of'} the iterations (the paper's {name})")
               for name, ratio in (BUILT or {}).get("mask_ratios", {}).items()]
# generate's options below, by keyword: the run options', and the run folder's snapshot interval
GENERATE_OPTIONS = [option["keyword"] for option in [*(BUILT or {}).get("options", ()),
                                                     *([BUILT["snapshot_every"]] if BUILT else [])]]


def run_option_property(option: dict, update=None, **more):
    """A Blender property of a run option as built.json describes it (vdm_mitsuba.blender.extension.panel_options)."""
    common = {"name": option["label"], "description": f"{option['help']} ({option['flag']})",
              "default": option["default"], **more}
    if option["choices"]:
        return EnumProperty(items=[(c, c, "") for c in option["choices"]], update=update, **common)
    limits = {key: option[key] for key in ("min", "max") if option[key] is not None}
    kind = {"int": IntProperty, "float": FloatProperty}.get(option["type"], StringProperty)
    return kind(**common, **(limits if kind is not StringProperty else {}))


def built() -> dict:
    if BUILT is None:
        raise RuntimeError(f"{BUILT_JSON} is missing: install the zip that vdm-mitsuba blender-extension builds")
    return BUILT


def sculpt_resolution(**more):
    """Brush from Sculpt's resolution: fit's, its label, default and limits."""
    return run_option_property(built()["fit_resolution"], **more)


def text_options(update=None) -> dict:
    """Brush from Text's properties; ``update`` is called when the prompt or guidance changes."""
    return {
        "prompt": StringProperty(name="Prompt", description="what to sculpt; Compel weights: word+, word++, word-, "
                                 "(some words)1.3", default="", update=update),
        **{option["keyword"]: run_option_property(option, update if option["keyword"] == "guidance" else None)
           for option in built()["options"]},
        "snapshot_every": run_option_property(built()["snapshot_every"]),
        "init_from_sculpt": BoolProperty(name="Start from Sculpt", description="the active sculpt, fitted, is the "
                                         "initial shape (generate --init)", default=False),
        "mask_group": StringProperty(name="Mask Group", description="vertex group of the active sculpt whose "
                                     "weights are the region mask (white = free to move)", default=""),
        "mask_ratio": EnumProperty(name="Mask Ratio", items=MASK_RATIOS, default="1"),
    }


def generate_options(options) -> dict:
    """generate's options of ``options`` (an operator or the panel's settings) by keyword, those left empty out."""
    return {key: getattr(options, key) for key in GENERATE_OPTIONS if getattr(options, key) != ""}


def copy_options(source, target) -> None:
    for key in text_options():
        setattr(target, key, getattr(source, key))


# How to get the text guidance, for the panel and Preferences: the extension carries no torch and
# no diffusion model (extensions.blender.org takes no code fetched at run time), so Brush from
# Text runs generate in an environment of the artist's own (docs/install.md).
GUIDANCE_STEPS = ("Brush from Text needs the text guidance, which the extension does not carry:",
                  'a Python 3.11+ environment of its own with: pip install "vdm-mitsuba[text]"',
                  "then its vdm-mitsuba in Preferences > Add-ons > vdm-mitsuba > Text Guidance")
GUIDANCE_GPU = {
    "win32": "Windows: torch's CUDA build and an NVIDIA driver 535+ (Device cuda); the file is "
             "ENV\\Scripts\\vdm-mitsuba.exe",
    "darwin": "macOS: Apple Silicon runs Stable Diffusion on its GPU (Device mps, fp32) with PyPI's torch; Mitsuba "
              "needs Homebrew's LLVM (brew install llvm); the file is ENV/bin/vdm-mitsuba",
    "linux": "Linux: torch's CUDA build and an NVIDIA driver 535+ (Device cuda); the file is ENV/bin/vdm-mitsuba",
}


def guidance_steps() -> tuple:
    """GUIDANCE_STEPS and this system's line of GUIDANCE_GPU."""
    return (*GUIDANCE_STEPS, GUIDANCE_GPU.get(sys.platform, GUIDANCE_GPU["linux"]))


def _prompt_changed(self, context):
    check_prompt(self)


class VDM_MITSUBA_PG_settings(bpy.types.PropertyGroup):
    """The panel's fields (scene.vdm_mitsuba)."""

    __annotations__ = dict(text_options(_prompt_changed),
                           weights=StringProperty(name="Weights", default=""),
                           sculpt_resolution=sculpt_resolution(),
                           details_base=PointerProperty(type=bpy.types.Object, name="Mesh at Rest",
                                                        description="Brushes from Details: the sculpt before its "
                                                        "details (same vertices), when it has no Multires; none: "
                                                        "estimated", poll=lambda _, obj: obj.type == "MESH"),
                           in_axes=EnumProperty(name="Channels", items=AXES, default="blender"),
                           library_file=StringProperty(name="File", default="vdm-mitsuba.blend"),
                           catalog=StringProperty(name="Catalog", default=""))


class VDM_MITSUBA_preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    guidance: StringProperty(name="Text Guidance", subtype="FILE_PATH", default="",
                             description="the vdm-mitsuba of an environment with vdm-mitsuba[text], for Brush from "
                                         "Text (the other brushes run on the extension's own wheels)")
    runs_folder: StringProperty(name="Runs Folder", subtype="DIR_PATH", default="",
                                description="where each run gets its folder (default: the extension's user folder)")

    def draw(self, context):
        self.layout.prop(self, "guidance")
        if not self.guidance:
            for line in guidance_steps():
                self.layout.label(text=line)
        self.layout.prop(self, "runs_folder")


CLASSES = (VDM_MITSUBA_PG_settings, VDM_MITSUBA_preferences)
