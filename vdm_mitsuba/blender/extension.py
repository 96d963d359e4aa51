"""``blender-extension``: the Blender 4.3+ extension zip (an add-on) built from this package.

The zip holds ``blender_manifest.toml``, the add-on's modules (``vdm_mitsuba/blender/addon/``),
``blender/assets.py`` as ``blender_assets.py`` (the brush settings that ``blender-brush`` and
``blender-library`` use, so
Blender's brushes have one definition) and ``built.json``, which records the absolute path of the
``vdm-mitsuba`` executable that built it (the default of the add-on's preference) and the
generate options its panel offers, as the run options' table has them (``panel_options``). The add-on
imports only bpy, numpy and the standard library and runs that executable for every piece of work,
so Blender's Python needs none of this package's dependencies.
"""
import json
import shutil
import sys
import zipfile
from pathlib import Path

from .. import __version__
from ..config import run_options
from ..errors import InputError
from ..files import atomic_path, check_output_path
from . import assets

SOURCE = Path(__file__).with_name("addon")
ID = "vdm_mitsuba"  # the add-on's package name in Blender: bl_ext.<repository>.vdm_mitsuba
MANIFEST = f'''\
schema_version = "1.0.0"
id = "{ID}"
version = "{__version__}"
name = "vdm-mitsuba"
tagline = "VDM sculpt brushes from a sculpt, a prompt or EXR files"
maintainer = "vdm-mitsuba developers"
type = "add-on"
blender_version_min = "4.3.0"
license = ["SPDX:GPL-3.0-or-later"]
tags = ["Sculpt"]

[permissions]
files = "Export sculpts, read and write brush files and run folders"
'''


# generate's options on the add-on's panel, in its order
PANEL_OPTIONS = ("model", "iterations", "resolution", "render_res", "views", "guidance", "cfg_scale", "seed", "device",
                 "negative_prompt")


def panel_options() -> list[dict]:
    """The PANEL_OPTIONS as the add-on makes its properties of them: keyword, flag, label, help,
    type (int, float, str), generate's default, limits (min, max; None for none) and choices,
    from the one table of run options (vdm_mitsuba.config.run_options)."""
    options = {option.keyword: option for option in run_options("generate")}
    return [{"keyword": o.keyword, "flag": o.flag, "label": o.label, "help": o.help, "type": o.type.__name__,
             "default": o.default, "min": o.limits[0], "max": o.limits[1], "choices": list(o.choices or ())}
            for o in (options[keyword] for keyword in PANEL_OPTIONS)]


def default_executable() -> Path:
    """The ``vdm-mitsuba`` beside this Python (a venv's bin folder), else the one on PATH."""
    beside = Path(sys.executable).absolute().with_name("vdm-mitsuba")
    found = beside if beside.is_file() else shutil.which("vdm-mitsuba")
    if found is None:
        raise InputError("no vdm-mitsuba executable beside this Python or on PATH: pass executable=PATH")
    return Path(found).absolute()


def build_extension(out, executable=None) -> Path:
    """Writes the extension zip ``out`` (atomically); the add-on runs ``executable`` (default
    ``default_executable()``) unless the artist sets another in its preferences."""
    out = check_output_path(out)
    if out.suffix.lower() != ".zip":
        raise InputError(f"{out}: expected an extension file name ending in .zip")
    executable = Path(executable).absolute() if executable is not None else default_executable()
    if not executable.is_file():
        raise InputError(f"executable {executable}: no such file", "executable")
    with atomic_path(out) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("blender_manifest.toml", MANIFEST)
        archive.writestr("built.json", json.dumps({"executable": str(executable), "version": __version__,
                                                   "options": panel_options()}, indent=1))
        archive.write(assets.__file__, "blender_assets.py")
        for module in sorted(SOURCE.glob("*.py")):
            archive.write(module, module.name)
    return out
