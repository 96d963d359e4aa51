"""Where the add-on's runs go: the preferences' runs folder (default: the extension's user
folder), a folder of its own for each run, and the fields' names a run words its errors with."""
import sys
from datetime import datetime
from pathlib import Path

import bpy

from .naming import slug
from .scene import UserError


def preferences():
    return bpy.context.preferences.addons[__package__].preferences


def runs_folder() -> Path:
    chosen = preferences().runs_folder
    folder = Path(bpy.path.abspath(chosen)) if chosen else Path(bpy.utils.extension_path_user(__package__, path="runs",
                                                                                              create=True))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


# Windows refuses paths past 260 characters (MAX_PATH) unless long paths are enabled; the deepest
# file a run writes lies about 60 characters below its folder (brush_snapshots/iter_000500_views.png).
LONGEST_FOLDER = 260 - 64


def new_folder(name: str) -> Path:
    """RUNS/NAME-YYYYmmdd-HHMMSS[-k]: a folder of its own for each run (NAME the slug, 40 characters
    at most); on Windows one whose files would pass 260 characters is refused, with the fix."""
    stem = f"{slug(name)[:40]}-{datetime.now():%Y%m%d-%H%M%S}"
    if sys.platform == "win32" and len(str(runs_folder() / stem)) + 2 > LONGEST_FOLDER:
        raise UserError(f"{runs_folder()}: too long a path for Windows (a run's files would pass 260 characters): "
                        "choose a shorter Runs Folder in Preferences > Add-ons > vdm-mitsuba")
    for k in range(1000):
        folder = runs_folder() / (stem if k == 0 else f"{stem}-{k}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue
    raise UserError(f"{runs_folder()}: could not make a run folder")


def labels(fields) -> dict:
    """The names of the fields of ``fields`` (an operator, or a property group) by keyword: they
    are named as the CLI's keywords."""
    properties = getattr(fields, "properties", fields).bl_rna.properties  # an operator keeps its fields apart
    return {p.identifier: p.name for p in properties if p.identifier != "rna_type"}
