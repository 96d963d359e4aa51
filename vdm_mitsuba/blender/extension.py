"""``blender-extension``: the Blender 4.3+ extension, one zip per platform carrying its own wheels.

Each zip holds ``blender_manifest.toml`` (its one platform, and its wheels), the add-on's modules
(``vdm_mitsuba/blender/addon/``), the package's modules it shares (``SHARED``:
``assets/in_blender.py`` as ``blender_assets.py``, the brush settings that ``blender-brush`` and
``blender-library`` use; ``naming.py``, the names and tool sizes of brushes; ``wording.py``,
errors as data), ``built.json`` (``built``: the options its fields offer as the run options'
table has them, the snapshot interval, the names of a run folder's files, the commands that need
the text guidance) and ``wheels/``: this package's own wheel, and scipy, OpenEXR, libigl, pillow,
tqdm and tomli-w for the platform's tags, for Blender 4.3 to 5.0's Python 3.11 and 5.1's 3.13
(Blender installs the ones its Python takes, SPEC section 8). Not numpy, which Blender has, nor
torch, Mitsuba or VTK: inside Blender the runs are fit's and pick's bakes, export and the library,
each a subprocess of Blender's own Python on these wheels; the text guidance is an environment of
the artist's own (docs/install.md). The wheels are fetched once by ``pip download`` into a cache.
"""
import base64
import hashlib
import io
import json
import os
import platform
import subprocess
import sys
import zipfile
from pathlib import Path

from .. import __version__, axes, naming, wording
from ..assets import in_blender as assets
from ..config import FOLDER_OPTIONS, MASK_RATIOS, SNAPSHOT_EVERY, run_options
from ..errors import InputError
from ..exchange import retry
from ..exchange.atomic import atomic_path, check_output_folder
from ..runs.folder import STATUS_SUFFIX, STOP_SUFFIX
from ..wording import Words, named

SOURCE = Path(__file__).with_name("addon")
PACKAGE = Path(__file__).resolve().parents[1]  # vdm_mitsuba/, as installed: its files make the zip's own wheel
ID = "vdm_mitsuba"  # the add-on's package name in Blender: bl_ext.<repository>.vdm_mitsuba
# Blender's platform names, each with the pip platform tags its wheels are fetched for, best
# first: glibc 2.28 and macOS 11 (Intel) or 12 (Apple Silicon: scipy's arm64 wheels start there)
# as Blender 4.3+ asks, 64-bit Windows. pip takes older macOS tags by itself, not older manylinux ones.
PLATFORMS = {"windows-x64": ("win_amd64",), "macos-arm64": ("macosx_12_0_arm64",),
             "macos-x64": ("macosx_11_0_x86_64",),
             "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64",
                           "manylinux2014_x86_64")}
PYTHONS = ("3.11", "3.13")  # Blender 4.3 to 5.0, and 5.1
# What the runs inside Blender import, beside Blender's own numpy; scipy 1.15 takes numpy from
# 1.23.5 (Blender 4.3's) to 2.x (5.1's 2.3), where 1.17 needs 1.26.4.
WHEELS = ("scipy>=1.15,<1.16", "OpenEXR==3.5.3", "libigl==2.6.3", "pillow>=10,<13", "tqdm>=4.66", "tomli-w==1.2.0")
MAX_BYTES = 150 * 2 ** 20  # a zip per platform stays under this (what extensions.blender.org takes comfortably)
# The commands the add-on runs in the text guidance's environment (its Preferences), not on the wheels.
TEXT_COMMANDS = ("generate", "prompt-weights")
# The commands the add-on builds command lines of (built.json carries their flags).
ADDON_COMMANDS = ("fit", "pick", "harvest", "export", "blender-library", *TEXT_COMMANDS)
MANIFEST = '''\
schema_version = "1.0.0"
id = "{id}"
version = "{version}"
name = "vdm-mitsuba"
tagline = "VDM sculpt brushes from a sculpt, a prompt or EXR files"
maintainer = "vdm-mitsuba developers"
type = "add-on"
blender_version_min = "4.3.0"
license = ["SPDX:GPL-3.0-or-later"]
tags = ["Sculpt"]
platforms = ["{platform}"]
wheels = [
{wheels}
]

[permissions]
files = "Export sculpts, read and write brush files and run folders"
'''


# generate's options on the add-on's panel, in its order
PANEL_OPTIONS = ("model", "iterations", "resolution", "render_res", "views", "guidance", "cfg_scale", "seed", "device",
                 "negative_prompt")
# The package's modules the add-on imports, and their names in the zip.
SHARED = {assets: "blender_assets.py", naming: "naming.py", wording: "wording.py", retry: "retry.py"}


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


def built(flags: dict) -> dict:
    """What built.json says: the version; generate's panel options; fit's resolution (Brush from
    Sculpt's field); the snapshot interval as a field; the names of a run folder's status and
    stop files beside OUT.exr; the commands that run in the text guidance's environment;
    ``flags``, those of the commands the add-on runs (vdm_mitsuba.cli.extension.command_flags);
    the channel presets an EXR is read in (export's
    --in-axes) and the paper's mask-ratio presets."""
    snapshots = FOLDER_OPTIONS["snapshot_every"]
    fit_resolution = next(option for option in run_options("fit") if option.keyword == "resolution")
    return {"version": __version__, "options": panel_options(),
            "fit_resolution": option_fields(fit_resolution),
            "snapshot_every": {"keyword": "snapshot_every", "flag": snapshots.flag, "label": snapshots.label,
                               "help": snapshots.help, "type": "int", "default": SNAPSHOT_EVERY["generate"],
                               "min": snapshots.limits[0], "max": snapshots.limits[1], "choices": []},
            "run_files": {"status": STATUS_SUFFIX, "stop": STOP_SUFFIX}, "text_commands": list(TEXT_COMMANDS),
            "flags": flags, "in_axes": list(axes.PRESETS), "mask_ratios": MASK_RATIOS}


def this_platform() -> str:
    """Blender's name of this machine's platform; InputError where Blender has none of ours."""
    machine = platform.machine().lower()
    arch = {"amd64": "x64", "x86_64": "x64", "arm64": "arm64", "aarch64": "arm64"}.get(machine, machine)
    system = {"win32": "windows", "darwin": "macos"}.get(sys.platform, "linux")
    name = f"{system}-{arch}"
    if name not in PLATFORMS:
        raise InputError(Words("this machine is ", name, ": name one of ", ", ".join(PLATFORMS), " with ",
                               named("platform", "PLATFORM")))
    return name


def default_cache() -> Path:
    """Where the wheels are kept between builds: the user's cache folder."""
    base = os.environ.get("LOCALAPPDATA") if sys.platform == "win32" else os.environ.get("XDG_CACHE_HOME")
    return Path(base or Path.home() / ".cache") / "vdm-mitsuba" / "wheels"


def fetch_wheels(blender_platform: str, cache: Path) -> list[Path]:
    """The WHEELS for ``blender_platform`` and each of PYTHONS, from the package index into
    ``cache``/PLATFORM/PYTHON (pip keeps the files it already has); InputError with pip's last
    line when they cannot be fetched."""
    found = []
    for python in PYTHONS:
        folder = cache / blender_platform / python
        folder.mkdir(parents=True, exist_ok=True)
        done = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps",
                               "--only-binary=:all:", *(f"--platform={tag}" for tag in PLATFORMS[blender_platform]),
                               "--python-version",
                               python, "--implementation", "cp", "--dest", str(folder), *WHEELS],
                              capture_output=True, text=True)
        if done.returncode != 0:
            lines = [line for line in (done.stderr + done.stdout).splitlines() if line.strip()]
            raise InputError(f"{blender_platform}: pip could not fetch the wheels for Python {python}: "
                             f"{lines[-1] if lines else f'exit status {done.returncode}'}")
        names = {requirement_name(spec) for spec in WHEELS}
        wheels = sorted(p for p in folder.glob("*.whl") if wheel_name(p) in names)
        newest = {}  # a cache kept across versions may hold older ones: the newest of each
        for wheel in wheels:
            newest[wheel_name(wheel)] = max(newest.get(wheel_name(wheel), wheel), wheel, key=wheel_version)
        found += [wheel for wheel in sorted(newest.values()) if wheel.name not in {w.name for w in found}]
    return found  # a pure-Python wheel (tqdm, tomli-w) once


def requirement_name(spec: str) -> str:
    return normalised(spec.split(">")[0].split("<")[0].split("=")[0])


def normalised(name: str) -> str:
    return name.lower().replace("-", "_").replace(".", "_")


def wheel_name(wheel: Path) -> str:
    return normalised(wheel.name.split("-")[0])


def wheel_version(wheel: Path) -> tuple:
    return tuple(int(part) if part.isdigit() else 0 for part in wheel.name.split("-")[1].split("."))


def own_wheel() -> tuple[str, bytes]:
    """This package's wheel (py3-none-any), made from its installed files: its file name and bytes."""
    dist = f"vdm_mitsuba-{__version__}.dist-info"
    files = {f"vdm_mitsuba/{p.relative_to(PACKAGE).as_posix()}": p.read_bytes()
             for p in sorted(PACKAGE.rglob("*")) if p.is_file() and "__pycache__" not in p.parts
             and p.suffix not in (".pyc", ".pyo")}
    files[f"{dist}/METADATA"] = f"Metadata-Version: 2.1\nName: vdm-mitsuba\nVersion: {__version__}\n".encode()
    files[f"{dist}/WHEEL"] = b"Wheel-Version: 1.0\nGenerator: vdm-mitsuba\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    files[f"{dist}/top_level.txt"] = b"vdm_mitsuba\n"
    record = [f"{name},sha256={record_hash(data)},{len(data)}" for name, data in files.items()]
    files[f"{dist}/RECORD"] = ("\n".join(record + [f"{dist}/RECORD,,"]) + "\n").encode()
    name = f"vdm_mitsuba-{__version__}-py3-none-any.whl"
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as wheel:
        for path, data in files.items():
            wheel.writestr(zipfile.ZipInfo(path, date_time=(2025, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
    return name, buffer.getvalue()


def record_hash(data: bytes) -> str:
    return base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def zip_name(blender_platform: str) -> str:
    """The zip's file name, as ``blender_ext.py build --split-platforms`` names its own."""
    return f"{ID}-{__version__}-{blender_platform.replace('-', '_')}.zip"


def build_extension(out, flags: dict, platforms=None, cache=None) -> list[Path]:
    """Writes one extension zip per platform (default: this machine's; ``"all"``: every one of
    PLATFORMS) into folder ``out``, each atomically; ``flags``: those of the commands the add-on
    runs, by keyword (the CLI's: vdm_mitsuba.cli.extension.command_flags); ``cache``: where the
    fetched wheels are kept (default ``default_cache()``). The zips' paths."""
    out = check_output_folder(out)
    if out.suffix.lower() == ".zip":
        raise InputError(Words(named("out", out), ": expected a folder (one zip per platform goes into it)"))
    if out.is_file():
        raise InputError(Words(named("out", out), ": a file, not a folder"))
    chosen = [this_platform()] if platforms is None else list(PLATFORMS) if platforms == "all" else [platforms]
    for name in chosen:
        if name not in PLATFORMS:
            raise InputError.bad_value("platform", name, f"one of {', '.join(PLATFORMS)} or all")
    cache = Path(cache) if cache is not None else default_cache()
    wheels = {name: fetch_wheels(name, cache) for name in chosen}  # all fetched before any zip is written
    own = own_wheel()
    return [write_zip(out / zip_name(name), name, wheels[name], own, built(flags)) for name in chosen]


def write_zip(path: Path, blender_platform: str, wheels: list[Path], own: tuple[str, bytes],
              described: dict) -> Path:
    listed = [own[0], *(w.name for w in wheels)]
    manifest = MANIFEST.format(id=ID, version=__version__, platform=blender_platform,
                               wheels="\n".join(f'  "./wheels/{name}",' for name in listed))
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("blender_manifest.toml", manifest)
        archive.writestr("built.json", json.dumps(described, indent=1))
        for module, name in SHARED.items():
            archive.write(module.__file__, name)
        for module in sorted(SOURCE.glob("*.py")):
            archive.write(module, module.name)
        archive.writestr(f"wheels/{own[0]}", own[1], zipfile.ZIP_STORED)
        for wheel in wheels:  # a wheel is a zip already: stored as it is
            archive.write(wheel, f"wheels/{wheel.name}", zipfile.ZIP_STORED)
    if path.stat().st_size > MAX_BYTES:
        size = path.stat().st_size
        path.unlink()
        raise InputError(f"{path.name}: {size / 2 ** 20:.0f} MB, over the {MAX_BYTES // 2 ** 20} MB an extension "
                         "may take")
    return path
