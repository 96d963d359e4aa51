"""Chooses the Mitsuba variant in one place and makes Dr.Jit's llvm backend safe to load.

Dr.Jit 1.5 aborts the whole process inside LLVM 15 ("Cannot select ... fmaximum"), the
default libLLVM on Debian 12, so the library is located here and handed to Dr.Jit through
``DRJIT_LIBLLVM_PATH`` before drjit is first imported (SPEC section 4).
"""
import glob
import os
import re
import sys

from .errors import InputError
from .wording import Words, hint, named

MIN_LLVM = 16
# mps: Stable Diffusion on Apple's GPU, Mitsuba on the CPU through LLVM (its Metal variant is not used)
VARIANTS = {"cpu": "llvm_ad_rgb", "cuda": "cuda_ad_rgb", "mps": "llvm_ad_rgb"}
DEVICES = tuple(VARIANTS)  # the devices a run, eval and the studio take: one list for every door
# Where each system keeps libLLVM (SPEC section 8): Debian's and Fedora's packages; Homebrew's
# formulas on macOS (Apple Silicon, then Intel; a versioned one, llvm@18, in its own folder); the
# LLVM installer's bin folder on Windows (also found on PATH, as Dr.Jit's DLL search finds it).
LLVM_GLOBS = {
    "linux": ["/usr/lib/*-linux-gnu/libLLVM*.so*", "/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/lib64/libLLVM*.so*"],
    "darwin": ["/opt/homebrew/Cellar/llvm*/*/lib/libLLVM.dylib", "/usr/local/Cellar/llvm*/*/lib/libLLVM.dylib"],
    "win32": ["C:/Program Files/LLVM/bin/LLVM-C.dll"],
}
# What to install where none is found, by system.
LLVM_FIX = {
    "linux": "Debian: apt-get install libllvm19, or run scripts/setup.sh",
    "darwin": "brew install llvm",
    "win32": "the LLVM installer from llvm.org, 16 or newer, with 'Add LLVM to the system PATH'",
}


def llvm_version(path: str) -> int | None:
    """Major version read from a libLLVM path (libLLVM-19.so, libLLVM.so.19.1, Homebrew's
    Cellar/llvm/19.1.7/lib/libLLVM.dylib or Cellar/llvm@18/...), or None (Windows' LLVM-C.dll)."""
    m = re.search(r"libLLVM(?:-(\d+)|\.so\.(\d+))", os.path.basename(path))
    if m:
        return int(m.group(1) or m.group(2))
    m = re.search(r"Cellar/llvm(?:@(\d+))?/(\d+)\.", path.replace("\\", "/"))
    return int(m.group(1) or m.group(2)) if m else None


def system_libllvms() -> list[str]:
    """This system's libLLVM files (LLVM_GLOBS; on Windows also an LLVM-C.dll on PATH)."""
    system = sys.platform if sys.platform in LLVM_GLOBS else "linux"
    found = {p for g in LLVM_GLOBS[system] for p in glob.glob(g)}
    if system == "win32":
        found |= {str(path) for folder in os.environ.get("PATH", "").split(os.pathsep) if folder
                  for path in [os.path.join(folder, "LLVM-C.dll")] if os.path.isfile(path)}
    return sorted(found)


def find_libllvm(candidates: list[str] | None = None) -> str | None:
    """The newest libLLVM >= MIN_LLVM among ``candidates`` (default: the system's), or None; on
    Windows an LLVM-C.dll, whose name carries no version, counts (Dr.Jit checks it as it loads)."""
    if candidates is None:
        candidates = system_libllvms()
        if sys.platform == "win32" and candidates:
            return candidates[0]
    usable = [(llvm_version(p), p) for p in candidates if (llvm_version(p) or 0) >= MIN_LLVM]
    return max(usable)[1] if usable else None


def configure_llvm() -> str:
    """Sets DRJIT_LIBLLVM_PATH to a usable libLLVM; raises InputError if there is none."""
    if "drjit" in sys.modules:
        return os.environ.get("DRJIT_LIBLLVM_PATH", "")
    given = os.environ.get("DRJIT_LIBLLVM_PATH")
    if given:
        version = llvm_version(given)
        if not os.path.exists(given) or (version is not None and version < MIN_LLVM):
            raise InputError(f"DRJIT_LIBLLVM_PATH={given}: expected an existing libLLVM {MIN_LLVM} or newer")
        return given
    found = find_libllvm()
    if found is None:
        fix = LLVM_FIX.get(sys.platform, LLVM_FIX["linux"])
        raise InputError(
            f"no libLLVM {MIN_LLVM}+ found for Dr.Jit's llvm backend (LLVM 15 crashes it); "
            f"install one ({fix}) or point DRJIT_LIBLLVM_PATH at it")
    os.environ["DRJIT_LIBLLVM_PATH"] = found
    return found


def cuda_problem() -> str | None:
    """Why 'cuda' cannot run here, or None: it needs both torch's CUDA (the tensors, the diffusion
    model) and Dr.Jit's own CUDA backend (the renderer), which loads the driver by itself and can
    fail where torch works. The one CUDA rule: runs refuse by it, ``doctor`` reports it."""
    import torch

    if not torch.cuda.is_available():
        return "no CUDA device is available here"
    try:  # drjit loads below; a later llvm use in this process (a CPU comparison) must find a safe libLLVM
        configure_llvm()
    except InputError:
        pass  # the CUDA backend needs no libLLVM
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.CUDA):
        return ("torch sees a GPU but Dr.Jit's CUDA backend did not start (its driver check failed: libcuda.so "
                "missing or too old)")
    return None


def check_device(device: str) -> None:
    """Raises a one-line InputError unless ``device`` can run here."""
    if device not in DEVICES:
        raise InputError.bad_value("device", device, f"one of {', '.join(DEVICES)}")
    if device == "cuda" and (problem := cuda_problem()) is not None:
        raise InputError(Words(named("device", device), f": {problem}; use ", hint("device", "cpu")))
    if device == "mps" and (problem := mps_problem()) is not None:
        raise InputError(Words(named("device", device), f": {problem}; use ", hint("device", "cpu")))


def mps_problem() -> str | None:
    """Why 'mps' cannot run here, or None (Apple Silicon, macOS 12.6+, an arm64 Python and torch)."""
    import torch

    if not torch.backends.mps.is_available():
        return "no Apple MPS device is available here (Apple Silicon with an arm64 Python)"
    return None


def mitsuba(device: str = "cpu"):
    """The mitsuba module with the variant for ``device`` ('cpu' -> llvm_ad_rgb, 'cuda' -> cuda_ad_rgb)."""
    check_device(device)
    if VARIANTS[device].startswith("llvm"):
        configure_llvm()
    import mitsuba as mi

    variant = VARIANTS[device]
    if mi.variant() != variant:
        try:
            mi.set_variant(variant)
        except (ImportError, AttributeError, RuntimeError) as err:
            raise InputError(Words(named("device", device), f": Mitsuba variant {variant} is unavailable here "
                                   f"({err})")) from None
    return mi
