"""``blender-extension``: the Blender 4.3+ extension zip (an add-on) built from this package.

The zip holds ``blender_manifest.toml``, the add-on's modules (``vdm_mitsuba/blender/addon/``),
the package's modules it shares (``SHARED``: ``assets/in_blender.py`` as ``blender_assets.py``, the
brush settings that ``blender-brush`` and ``blender-library`` use; ``naming.py``, the names and
tool sizes of brushes; ``wording.py``, errors as data), so each has one definition, and
``built.json`` (``built``): the absolute path of the ``vdm-mitsuba`` executable that built it
(the default of the add-on's preference), the options its fields offer as the run options'
table has them (labels, defaults, limits, choices), the snapshot interval, and the names of a
run folder's files. The add-on imports only bpy, numpy and the standard library and runs that
executable for every piece of work, so Blender's Python needs none of this package's dependencies.
"""
import json
import shutil
import sys
import zipfile
from pathlib import Path

from .. import __version__, naming, wording
from ..assets import in_blender as assets
from ..config import FOLDER_OPTIONS, SNAPSHOT_EVERY, run_options
from ..errors import InputError
from ..exchange.atomic import atomic_path, check_output_path
from ..runs.folder import STATUS_SUFFIX, STOP_SUFFIX
from ..wording import Words, hint, named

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
# The package's modules the add-on imports, and their names in the zip.
SHARED = {assets: "blender_assets.py", naming: "naming.py", wording: "wording.py"}


def option_fields(option) -> dict:
    """A run option as the add-on makes a property of it: keyword, flag, label, help, type
    (int, float, str), the command's default, limits (min, max; None for none) and choices."""
    return {"keyword": option.keyword, "flag": option.flag, "label": option.label, "help": option.help,
            "type": option.type.__name__, "default": option.default, "min": option.limits[0],
            "max": option.limits[1], "choices": list(option.choices or ())}


def panel_options() -> list[dict]:
    """The PANEL_OPTIONS, from the one table of run options (vdm_mitsuba.config.run_options)."""
    options = {option.keyword: option for option in run_options("generate")}
    return [option_fields(options[keyword]) for keyword in PANEL_OPTIONS]


def built(executable: Path) -> dict:
    """What built.json says: the executable and version; generate's panel options; fit's
    resolution (Brush from Sculpt's field); the snapshot interval as a field; the names of a
    run folder's status and stop files beside OUT.exr."""
    snapshots = FOLDER_OPTIONS["snapshot_every"]
    fit_resolution = next(option for option in run_options("fit") if option.keyword == "resolution")
    return {"executable": str(executable), "version": __version__, "options": panel_options(),
            "fit_resolution": option_fields(fit_resolution),
            "snapshot_every": {"keyword": "snapshot_every", "flag": snapshots.flag, "label": snapshots.label,
                               "help": snapshots.help, "type": "int", "default": SNAPSHOT_EVERY["generate"],
                               "min": snapshots.limits[0], "max": snapshots.limits[1], "choices": []},
            "run_files": {"status": STATUS_SUFFIX, "stop": STOP_SUFFIX}}


def default_executable() -> Path:
    """The ``vdm-mitsuba`` beside this Python (a venv's bin folder), else the one on PATH."""
    beside = Path(sys.executable).absolute().with_name("vdm-mitsuba")
    found = beside if beside.is_file() else shutil.which("vdm-mitsuba")
    if found is None:
        raise InputError(Words("no vdm-mitsuba executable beside this Python or on PATH: pass ",
                               hint("executable", text="PATH")))
    return Path(found).absolute()


def build_extension(out, executable=None) -> Path:
    """Writes the extension zip ``out`` (atomically); the add-on runs ``executable`` (default
    ``default_executable()``) unless the artist sets another in its preferences."""
    out = check_output_path(out)
    if out.suffix.lower() != ".zip":
        raise InputError(f"{out}: expected an extension file name ending in .zip")
    executable = Path(executable).absolute() if executable is not None else default_executable()
    if not executable.is_file():
        raise InputError(Words(named("executable", executable), ": no such file"))
    with atomic_path(out) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("blender_manifest.toml", MANIFEST)
        archive.writestr("built.json", json.dumps(built(executable), indent=1))
        for module, name in SHARED.items():
            archive.write(module.__file__, name)
        for module in sorted(SOURCE.glob("*.py")):
            archive.write(module, module.name)
    return out
