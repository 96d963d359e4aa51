"""What this machine can do and what is missing, item by item, each with its fix (``vdm-mitsuba doctor``).

Quick (no model is loaded: a cached model is found and its remembered check read, never hashed)
and safe: an item whose check fails, an import error included, is reported as that item's
finding, never as a crash of the whole report.
"""
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from . import diffusion, hub
from .errors import InputError

SETUP = "bash scripts/setup.sh"


@dataclass(frozen=True)
class Finding:
    """One row: what was checked, whether it is usable here, what was found, and how to fix it."""

    item: str
    ok: bool
    status: str
    fix: str = ""


# Each system's fix for a missing libLLVM and for torch without a GPU build (SPEC section 8).
LLVM_FIXES = {
    "linux": f"{SETUP} (installs libllvm19) or point DRJIT_LIBLLVM_PATH at a libLLVM 16+",
    "darwin": "brew install llvm (Dr.Jit finds Homebrew's Cellar/llvm/*/lib/libLLVM.dylib; a versioned formula such "
              "as llvm@18 needs DRJIT_LIBLLVM_PATH=$(brew --prefix llvm@18)/lib/libLLVM.dylib)",
    "win32": "the LLVM installer from llvm.org (16+) with 'Add LLVM to the system PATH' (Dr.Jit loads LLVM-C.dll "
             "from PATH), or DRJIT_LIBLLVM_PATH=C:\\Program Files\\LLVM\\bin\\LLVM-C.dll; --device cuda needs none",
}
TORCH_FIXES = {
    "linux": "PyPI's torch for Linux is the CUDA build: pip install --force-reinstall torch (an NVIDIA driver 535+)",
    "darwin": "no CUDA on macOS: --device cpu (Apple Silicon: PyPI's arm64 torch; Intel Macs stop at torch 2.2.2, "
              "older than this package needs)",
    "win32": "PyPI's torch for Windows is CPU-only: pip install torch --index-url "
             "https://download.pytorch.org/whl/cu128 (an NVIDIA driver 535+)",
}


def system_fix(fixes: dict) -> str:
    return fixes.get(sys.platform, fixes["linux"])


def llvm(item: str) -> Finding:
    from .backend import configure_llvm

    try:
        path = configure_llvm()
    except InputError as error:
        return Finding(item, False, str(error), system_fix(LLVM_FIXES))
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.LLVM):
        return Finding(item, False, f"Dr.Jit did not start its llvm backend with {path}",
                       "point DRJIT_LIBLLVM_PATH at a working libLLVM 16+")
    version = ".".join(map(str, dr.detail.llvm_version()))
    return Finding(item, True, f"libLLVM {version} ({path}), Dr.Jit {dr.__version__}")


def mitsuba_llvm(item: str) -> Finding:
    from .backend import configure_llvm

    try:  # Dr.Jit must not load an unsafe libLLVM (it starts, then aborts at the first render)
        configure_llvm()
    except InputError:
        return Finding(item, False, "not usable without a libLLVM 16+", "see the LLVM row")
    import mitsuba as mi

    if "llvm_ad_rgb" not in mi.variants():
        return Finding(item, False, f"Mitsuba {mi.__version__} has no llvm_ad_rgb", "pip install mitsuba==3.9.*")
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.LLVM):
        return Finding(item, False, "Dr.Jit's llvm backend did not start", "see the LLVM row")
    return Finding(item, True, f"Mitsuba {mi.__version__}: renders on the CPU")


def mitsuba_cuda(item: str) -> Finding:
    import torch

    from .backend import cuda_problem

    problem = cuda_problem()
    if problem is not None:
        fix = (f"torch {torch.__version__} here is a CPU-only build: {system_fix(TORCH_FIXES)}"
               if torch.version.cuda is None else "an NVIDIA GPU with an up-to-date driver (535+)")
        return Finding(item, False, problem, f"{fix}; --device cpu works without")
    import mitsuba as mi

    if "cuda_ad_rgb" not in mi.variants():
        return Finding(item, False, f"Mitsuba {mi.__version__} has no cuda_ad_rgb", "pip install mitsuba==3.9.*")
    return Finding(item, True, f"{torch.cuda.get_device_name()}: torch and Dr.Jit both see it")


def meshes(item: str) -> Finding:
    """What reads, maps and bakes meshes (pick, harvest, fit's bakes, stamp, previews): PyVista, libigl,
    SciPy."""
    from importlib.metadata import version

    import igl  # noqa: F401 (imported to find it broken here rather than in a run)
    import pyvista
    import scipy.sparse.linalg  # noqa: F401

    return Finding(item, True, f"PyVista {pyvista.__version__}, libigl {version('libigl')}, SciPy "
                               f"{version('scipy')}")


def _size(folder: Path) -> int:
    return sum(path.stat().st_size for path in folder.rglob("*") if path.is_file())


def diffusion_model(item: str) -> Finding:
    """The default model's cache copy and its remembered SHA256 check (the old id's when only it is cached)."""
    for model in (diffusion.DEFAULT_MODEL, diffusion.ORIGINAL_MODEL):
        folder = hub.cached_copy(model, diffusion.HUB_FILES)
        unet = folder / diffusion.ORIGINAL_UNET if folder else None
        if unet is None or not unet.is_file():
            continue
        found = f"{model} cached ({_size(folder) / 1e9:.2f} GB in {hub.hub_cache()})"
        checked = hub.remembered_sha256(unet, hub.cache_folder(model) / hub.CHECKS)
        if checked is None:
            return Finding(item, True, f"{found}; its UNet's SHA256 is checked at its first use (once)")
        if checked != diffusion.ORIGINAL_UNET_SHA256:
            return Finding(item, False, f"{found}; its UNet's SHA256 {checked} is not the original's: generate "
                                        "refuses it", f"delete {hub.cache_folder(model)} and run generate with network")
        use = "" if model == diffusion.DEFAULT_MODEL else f" (with --model {model})"
        return Finding(item, True, f"{found}; UNet SHA256 checked: the original weights{use}")
    return Finding(item, False, f"{diffusion.DEFAULT_MODEL} not in the Hugging Face cache ({hub.hub_cache()})",
                   f"the first generate with network fetches it ({diffusion.DOWNLOAD_BYTES / 1e9:.1f} GB, checked "
                   f"by SHA256); or copy {hub.cache_folder(diffusion.DEFAULT_MODEL).name} from a machine that has "
                   "it into that cache")


def clip_model(item: str) -> Finding:
    from .clip import DEFAULT_CLIP, HUB_FILES

    folder = hub.cached_copy(DEFAULT_CLIP, HUB_FILES)
    if folder is None or not (folder / "config.json").is_file():
        return Finding(item, False, f"{DEFAULT_CLIP} not in the Hugging Face cache",
                       "the first eval with network fetches it; or eval --no-clip, or --clip DIR")
    return Finding(item, True, f"{DEFAULT_CLIP} cached ({_size(folder) / 1e9:.2f} GB)")


def blender(item: str) -> Finding:
    from .assets.library import find_blender_python

    try:
        python = find_blender_python()
    except InputError as error:
        return Finding(item, False, str(error), "bash scripts/setup_blender.sh")
    done = subprocess.run([python, "-c", "import bpy; print(bpy.app.version_string)"], capture_output=True,
                          text=True, timeout=120)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return Finding(item, False, f"{python} cannot import bpy: {last}", "bash scripts/setup_blender.sh")
    return Finding(item, True, f"Blender {done.stdout.split()[-1]} ({python})")


def extras(item: str) -> Finding:
    """The extras installed (vdm_mitsuba.extras): the text guidance, the studio, Ray."""
    from .extras import EXTRAS, missing_modules

    missing = {extra: missing_modules(extra) for extra in EXTRAS}
    absent = [extra for extra, modules in missing.items() if modules]
    status = ", ".join(f"[{extra}] {'missing' if missing[extra] else 'installed'}" for extra in EXTRAS)
    return Finding(item, not absent, status, f'pip install "vdm-mitsuba[{",".join(absent)}]"' if absent else "")


def ray(item: str) -> Finding:
    try:
        import ray as module
    except ImportError as error:
        return Finding(item, False, f"cannot import ray: {error}", 'pip install "vdm-mitsuba[ray]"')
    return Finding(item, True, f"Ray {module.__version__}")


def chromium(item: str) -> Finding:
    path = shutil.which("chromium")
    if path is None:
        return Finding(item, False, "no chromium on PATH", f"{SETUP} (apt-get install chromium)")
    done = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=60)
    return Finding(item, True, f"{done.stdout.strip() or 'version unknown'} ({path})")


def disk(item: str) -> Finding:
    """Free space where the Hugging Face cache is (or would be made) against the default model's download."""
    cache = hub.hub_cache()
    folder = next(parent for parent in (cache, *cache.parents) if parent.exists())
    free = shutil.disk_usage(folder).free
    cached = hub.cached_copy(diffusion.DEFAULT_MODEL, diffusion.HUB_FILES)
    need = 0 if cached and (cached / diffusion.ORIGINAL_UNET).is_file() else diffusion.DOWNLOAD_BYTES
    return disk_finding(item, cache, free, need)


def disk_finding(item: str, cache: Path, free: int, need: int) -> Finding:
    status = f"{free / 1e9:.1f} GB free for {cache}"
    if need == 0:
        return Finding(item, True, f"{status}; the default model is already there")
    if free < need:
        return Finding(item, False, f"{status}; the default model's download needs {need / 1e9:.1f} GB",
                       "free space there, or set HF_HOME to a folder on a larger disk")
    return Finding(item, True, f"{status}; the default model's download needs {need / 1e9:.1f} GB")


CHECKS = (
    ("LLVM (Dr.Jit's llvm backend)", llvm),
    ("Mitsuba llvm_ad_rgb (--device cpu)", mitsuba_llvm),
    ("Mitsuba cuda_ad_rgb (--device cuda)", mitsuba_cuda),
    ("diffusion model (generate)", diffusion_model),
    ("CLIP model (eval)", clip_model),
    ("Blender (blender-library, harvest's library, the extension)", blender),
    ("Ray (batch --ray)", ray),
    ("Chromium (the studio's browser tests)", chromium),
    ("disk (Hugging Face cache)", disk),
    ("meshes (pick, harvest, fit's bakes, stamp, previews)", meshes),
    ("extras (text guidance, studio, Ray)", extras),
)


def findings() -> list[Finding]:
    """Every item's finding; a check that raises (a missing module, a broken install) becomes its finding."""
    rows = []
    for item, check in CHECKS:
        try:
            rows.append(check(item))
        except Exception as error:  # the report goes on whatever one item does
            reason = str(error).splitlines()[0] if str(error) else type(error).__name__
            rows.append(Finding(item, False, f"the check failed: {type(error).__name__}: {reason}",
                                f"{SETUP}, then run vdm-mitsuba doctor again"))
    return rows


def table(rows: list[Finding]) -> str:
    """The findings as plain text: one line per item (item, ok or MISSING, what was found), and
    under a missing item the fix."""
    width = max(len(row.item) for row in rows)
    lines = []
    for row in rows:
        lines.append(f"{row.item:<{width}}  {'ok' if row.ok else 'MISSING':<7}  {row.status}")
        if row.fix:
            lines.append(f"{'':<{width}}  {'':<7}  fix: {row.fix}")
    return "\n".join(lines) + "\n"


def as_json(rows: list[Finding]) -> list[dict]:
    """The findings as JSON-ready dicts (item, ok, status, fix)."""
    return [asdict(row) for row in rows]
