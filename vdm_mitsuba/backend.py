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
VARIANTS = {"cpu": "llvm_ad_rgb", "cuda": "cuda_ad_rgb"}
DEVICES = tuple(VARIANTS)  # the devices a run, eval and the studio take: one list for every door
_LLVM_GLOBS = ["/usr/lib/*-linux-gnu/libLLVM*.so*", "/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/lib64/libLLVM*.so*"]


def llvm_version(path: str) -> int | None:
    """Major version read from a libLLVM file name (libLLVM-19.so, libLLVM.so.19.1), or None."""
    m = re.search(r"libLLVM(?:-(\d+)|\.so\.(\d+))", os.path.basename(path))
    return int(m.group(1) or m.group(2)) if m else None


def find_libllvm(candidates: list[str] | None = None) -> str | None:
    """The newest libLLVM >= MIN_LLVM among ``candidates`` (default: the system's), or None."""
    if candidates is None:
        candidates = sorted({p for g in _LLVM_GLOBS for p in glob.glob(g)})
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
        raise InputError(
            f"no libLLVM {MIN_LLVM}+ found for Dr.Jit's llvm backend (LLVM 15 crashes it); "
            "install one (Debian: apt-get install libllvm19, or run scripts/setup.sh) "
            "or point DRJIT_LIBLLVM_PATH at it")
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


def mitsuba(device: str = "cpu"):
    """The mitsuba module with the variant for ``device`` ('cpu' -> llvm_ad_rgb, 'cuda' -> cuda_ad_rgb)."""
    check_device(device)
    if device == "cpu":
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
