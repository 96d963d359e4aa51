"""Brushes for Blender: ``blender-brush`` writes a script that makes one; ``blender-library``
writes a brush asset library (a .blend and its catalogs) made by real Blender.

The script: the artist opens it in Blender's Text Editor and runs it (Run Script) with a mesh
selected. It sets what SPEC section 3 lists: an image texture in Non-Color with extension EXTEND
and clamping off, area-plane mapping, vector displacement, constant falloff, anchored stroke. In
Blender 4.3 and later brushes are assets, so the new brush is marked as an asset of the open
file and activated through the asset system.

The library: one brush asset per EXR with the same settings (one definition, in
assets.py, which runs inside Blender), the image that ``export`` writes packed into the
file, a thumbnail from our shaded render, a description and a catalog. An artist registers the
folder in Preferences > File Paths > Asset Libraries and picks the brushes from the sculpt-mode
brush shelf. tests/integration/test_blender.py checks both in real Blender 5.0.1 by sculpting with them.
"""
import importlib.util
import inspect
import json
import os
import re
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..exchange.atomic import atomic_path, check_output_path
from ..exchange.images import read_exr
from ..naming import brush_name
from . import in_blender as assets

TEMPLATE = '''\
# Made by vdm-mitsuba blender-brush: creates the VDM sculpt brush {name!r} from
# {exr}
# Run in Blender 4.3 or later (Text Editor > Run Script) with a mesh object active.
import bpy

EXR = {exr!r}
NAME = {name!r}


{make_vdm_brush}


obj = bpy.context.active_object
if obj is None or obj.type != "MESH":
    raise RuntimeError("select a mesh object to sculpt on, then run this script again")
if obj.mode != "SCULPT":
    bpy.ops.object.mode_set(mode="SCULPT")  # area-plane mapping can only be set in sculpt mode

brush = make_vdm_brush(bpy, NAME, EXR)

if hasattr(bpy.ops.brush, "asset_activate"):  # brushes are assets since Blender 4.3
    brush.asset_mark()
    bpy.ops.brush.asset_activate(asset_library_type="LOCAL", relative_asset_identifier="Brush/" + brush.name)
else:
    bpy.context.tool_settings.sculpt.brush = brush
print("vdm-mitsuba: brush", repr(brush.name), "is active")
'''


def brush_script(exr, name: str | None = None) -> str:
    """The script's text for brush EXR ``exr`` (referenced by absolute path), named ``name`` or the file's stem."""
    exr = Path(exr).resolve()
    return TEMPLATE.format(exr=str(exr), name=name or exr.stem,
                           make_vdm_brush=inspect.getsource(assets.make_vdm_brush).rstrip())


def write_brush_script(exr, out, name: str | None = None) -> Path:
    """Checks ``exr`` is a readable VDM and writes the script to ``out`` (a .py file), atomically."""
    if Path(out).suffix != ".py":
        raise InputError(f"{out}: expected a script name ending in .py")
    read_exr(exr)
    with atomic_path(out) as tmp:
        Path(tmp).write_text(brush_script(exr, name))
    return Path(out)


# --- blender-library -------------------------------------------------------------------------

CATALOGS_FILE = "blender_assets.cats.txt"  # Blender reads an asset library's catalogs from this file
GEOMETRIC, SURFACE = "geometric structures", "surface details"  # the paper's two kinds of brush
STRUCTURE_HEIGHT = 0.25  # brush radii: a brush whose displacement reaches this far is a structure
PREVIEW_SIZE = 256  # pixels per side of the asset thumbnail (Blender shows previews up to 256)
SETTINGS = ("area-plane mapping, vector displacement (Non-Color image, no clamping, Extend), "
            "constant falloff, anchored stroke (click for the centre, drag for the size), strength 1")
_CATALOG_NAMESPACE = uuid.UUID("6c1f0d7e-0b4e-4f5e-9a57-5d6d2b1c8e0a")  # same path, same catalog ID

CATALOGS_HEADER = """\
# This is an Asset Catalog Definition file for Blender.
#
# Empty lines and lines starting with `#` will be ignored.
# The first non-ignored line should be the version indicator.
# Other lines are of the format "UUID:catalog/path/for/assets:simple catalog name"

VERSION 1

"""


class Library(NamedTuple):
    """What ``write_library`` wrote: the .blend, the names of the brushes added and of those updated
    (made from the same EXR before), all its brushes."""
    path: Path
    added: list[str]
    updated: list[str]
    brushes: list[str]


# The Blender application the extension runs in (bpy.app.binary_path; unset in the bpy module,
# whose own Python has bpy): its Python has no bpy, so a library is written by that application.
BLENDER_APP = "VDM_BLENDER"


def blender_command(blender: str, script, spec) -> list:
    """The command that runs ``script`` on ``spec`` in Blender: ``blender`` a Python with bpy, or
    the application that BLENDER_APP names (in the background, its factory settings, a failure of
    the script its exit status)."""
    if blender == os.environ.get(BLENDER_APP):
        return [blender, "--background", "--factory-startup", "--python-exit-code", "1", "--python", str(script),
                "--", str(spec)]
    return [blender, "-P", str(script), str(spec)]


def find_blender_python() -> str:
    """The Python with Blender's ``bpy``: $VDM_BLENDER_PYTHON, else .venv-blender beside this
    package's checkout or in the current folder, else this Python if it has bpy."""
    named = os.environ.get("VDM_BLENDER_PYTHON")
    if named:
        if not Path(named).is_file():
            raise InputError(f"VDM_BLENDER_PYTHON={named}: no such file (run: bash scripts/setup_blender.sh)")
        return named
    for root in (Path(__file__).resolve().parents[2], Path.cwd()):
        python = root / ".venv-blender" / "bin" / "python"
        if python.is_file():
            return str(python)
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    raise InputError("no Python with Blender's bpy module: run bash scripts/setup_blender.sh "
                     "(it makes .venv-blender) or set VDM_BLENDER_PYTHON")


def library_blender() -> str:
    """What writes a library: the Blender application BLENDER_APP names, else ``find_blender_python``'s."""
    return os.environ.get(BLENDER_APP) or find_blender_python()


def default_catalog(vdm: np.ndarray) -> str:
    """'geometric structures' when the (R, R, 3) brush displaces anything by STRUCTURE_HEIGHT brush
    radii or more (horns, ears: the paper starts these from a raised shape), else 'surface details'
    (cracks, scales: the paper starts these flat)."""
    return GEOMETRIC if float(np.linalg.norm(vdm, axis=-1).max()) >= STRUCTURE_HEIGHT else SURFACE


def check_catalog(path: str) -> str:
    """A catalog path as Blender writes it: parts joined by '/', none empty, no ':' or line breaks."""
    parts = [part.strip() for part in path.replace("\\", "/").split("/")]
    if not all(parts) or re.search(r"[:\r\n]", path):
        raise InputError.bad_value("catalog", path, "a catalog path like 'Text2VDM/horns' "
                                   "(parts separated by '/', none empty, no ':')")
    return "/".join(parts)


def read_catalogs(path: Path) -> dict:
    """{catalog path: UUID} in Blender's catalog definition file ``path`` (empty if there is none)."""
    if not path.is_file():
        return {}
    catalogs = {}
    for line in path.read_text().splitlines():
        fields = line.split(":")
        if line.startswith("#") or line.startswith("VERSION") or len(fields) < 2:
            continue
        try:
            catalogs[fields[1]] = str(uuid.UUID(fields[0]))
        except ValueError:
            raise InputError(f"{path}: expected Blender's asset catalog lines UUID:path:name, got {line!r}") from None
    return catalogs


def catalog_lines(catalogs: dict) -> str:
    """Blender's catalog definition file for {catalog path: UUID}, or the lines to add to one."""
    return "".join(f"{cid}:{path}:{path.replace('/', '-')}\n" for path, cid in catalogs.items())


def write_library(brushes: list, out, catalog: str | None = None, resolution: int | None = None,
                  in_axes: str = "blender") -> Library:
    """Writes brush EXRs ``brushes`` as brush assets into the .blend ``out`` (added to it if it exists),
    with their catalogs in blender_assets.cats.txt beside it; both atomically.

    Each brush is what ``export`` writes with its defaults (``resolution`` None keeps the EXR's
    size, faded to zero at the inscribed circle; ``in_axes`` the files' channels preset, as
    ``--in-axes``), packed; named by ``brush_name``; in ``catalog`` (a path like
    'Text2VDM/horns') or ``default_catalog``. A brush the file holds from the same EXR (by its
    absolute path) is updated under its own name; a new brush whose name is taken gets Blender's
    next free one (``horn.001``): no brush replaces another.
    """
    from ..config import brush_prompt
    from ..exchange.export import export_brush
    from ..preview import can_render, shaded_renders

    thumbnails = can_render()  # else (the Blender extension's runs) Blender's own thumbnails

    out = check_output_path(out)
    if out.suffix != ".blend":
        raise InputError(f"{out}: expected a library file name ending in .blend")
    if not brushes:
        raise InputError("expected at least one brush EXR")
    catalog = check_catalog(catalog) if catalog is not None else None
    sources = [Path(exr).resolve() for exr in brushes]
    twice = next((exr for k, exr in enumerate(brushes) if sources[k] in sources[:k]), None)
    if twice is not None:
        raise InputError(f"{twice}: given twice: expected each brush EXR once")
    prompts = [brush_prompt(exr) for exr in brushes]
    names = [brush_name(exr, prompt) for exr, prompt in zip(brushes, prompts, strict=True)]
    catalogs_path = out.parent / CATALOGS_FILE
    catalogs = read_catalogs(catalogs_path)
    known = dict(catalogs)
    with tempfile.TemporaryDirectory(prefix="vdm-library-") as work:
        work = Path(work)
        exported = [export_brush(exr, work / f"{k}.exr", resolution, source=in_axes)["vdm"]
                    for k, exr in enumerate(brushes)]
        python = library_blender()
        entries = []
        for k, (exr, prompt, name) in enumerate(zip(brushes, prompts, names, strict=True)):
            vdm = read_exr(exported[k])
            if thumbnails:
                np.save(work / f"{k}_preview.npy", shaded_renders(vdm, 1, PREVIEW_SIZE)[0])
            path = catalog or default_catalog(vdm)
            entries.append({"name": name, "source": str(sources[k]), "exr": str(exported[k]),
                            "preview": str(work / f"{k}_preview.npy") if thumbnails else None,
                            "catalog_id": catalogs.setdefault(path, str(uuid.uuid5(_CATALOG_NAMESPACE, path))),
                            "description": (f"Text2VDM brush for {prompt!r}. " if prompt else "VDM brush. ")
                            + f"Made by vdm-mitsuba from {Path(exr).name} ({vdm.shape[0]} px). Settings: {SETTINGS}."})
        with atomic_path(out) as tmp:
            spec = {"library": str(out) if out.is_file() else None, "save": str(tmp), "brushes": entries}
            (work / "spec.json").write_text(json.dumps(spec))
            # a user folder of its own: a Blender started on the artist's would sync the wheels of the
            # extensions it finds enabled there, and remove those of one not yet saved as enabled
            done = subprocess.run(blender_command(python, assets.__file__, work / "spec.json"), capture_output=True,
                                  text=True, env=dict(os.environ, BLENDER_USER_RESOURCES=str(work / "blender")))
            # assets.py's report is its last JSON line (Blender's application prints its own lines after it)
            printed = [line for line in done.stdout.splitlines() if line.startswith("{")]
            report = json.loads(printed[-1]) if done.returncode in (0, 2) and printed else {}
            if "error" in report:
                raise InputError(f"{out}: {report['error']}")
            if done.returncode != 0 or not report:
                raise RuntimeError(f"Blender ({python}) failed writing {out}:\n{done.stderr[-2000:]}")
            new = {path: cid for path, cid in catalogs.items() if path not in known}
            if new:
                with atomic_path(catalogs_path) as cats:
                    text = catalogs_path.read_text() if catalogs_path.is_file() else CATALOGS_HEADER
                    cats.write_text(text + ("" if text.endswith("\n") else "\n") + catalog_lines(new))
    return Library(out, report["added"], report["updated"], report["assets"])
