"""Finding a libLLVM Dr.Jit can use, and refusing one that would abort the process."""
import os
import subprocess
import sys

import pytest

from vdm_mitsuba.backend import check_device, find_libllvm, llvm_version
from vdm_mitsuba.errors import InputError


def test_llvm_version_from_file_names():
    assert llvm_version("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1") == 19
    assert llvm_version("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1") == 15
    assert llvm_version("/usr/lib/libfoo.so") is None


def test_newest_usable_llvm_is_chosen():
    candidates = ["/x/libLLVM-14.so.1", "/x/libLLVM-15.so", "/x/libLLVM.so.19.1", "/x/libLLVM-17.so"]
    assert find_libllvm(candidates) == "/x/libLLVM.so.19.1"
    assert find_libllvm(["/x/libLLVM-15.so", "/x/libLLVM-14.so"]) is None


def test_too_old_llvm_is_refused_before_drjit_loads(tmp_path):
    """LLVM 15 makes Dr.Jit abort the process; the CLI must stop first with a clear message."""
    old = tmp_path / "libLLVM-15.so.1"
    old.write_bytes(b"")
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=str(old))
    result = subprocess.run([sys.executable, "-m", "vdm_mitsuba.cli", "fit", "scenes/leaning_bump.exr",
                             "--out", str(tmp_path / "out.exr"), "--resolution", "8", "--iterations", "1"],
                            env=env, capture_output=True, text=True, timeout=120,
                            cwd=os.path.dirname(os.path.dirname(__file__)))
    assert result.returncode == 2, result.stderr
    assert "DRJIT_LIBLLVM_PATH" in result.stderr and "libLLVM 16 or newer" in result.stderr
    assert not (tmp_path / "out.exr").exists()


def test_an_unknown_device_is_named_as_the_api_takes_it():
    with pytest.raises(InputError) as raised:
        check_device("tpu")
    assert (str(raised.value), raised.value.keyword) == ("device = 'tpu': expected one of cpu, cuda, mps", "device")


def test_mps_is_stable_diffusion_on_apples_gpu_in_fp32():
    """mps renders with Mitsuba's llvm variant; without Apple's GPU (here) it is refused in one line
    with the fix; half precision is refused on it whatever the machine."""
    import torch

    from vdm_mitsuba.backend import VARIANTS
    from vdm_mitsuba.config import check_device_precision

    assert VARIANTS["mps"] == VARIANTS["cpu"] == "llvm_ad_rgb"
    if not torch.backends.mps.is_available():
        with pytest.raises(InputError) as raised:
            check_device("mps")
        assert str(raised.value) == ("device mps: no Apple MPS device is available here (Apple Silicon with an arm64 "
                                     "Python); use device='cpu'")
    for precision in ("bf16", "fp16"):
        with pytest.raises(InputError) as raised:
            check_device_precision("mps", precision)
        assert "fp32 on the mps device" in str(raised.value)
    check_device_precision("mps", "fp32")


def test_llvm_found_where_each_system_keeps_it():
    """Homebrew's versioned folders on macOS give the version; Windows' LLVM-C.dll has none in its name."""
    from vdm_mitsuba.backend import LLVM_FIX, LLVM_GLOBS

    assert llvm_version("/opt/homebrew/Cellar/llvm/19.1.7/lib/libLLVM.dylib") == 19
    assert llvm_version("/usr/local/Cellar/llvm@18/18.1.8/lib/libLLVM.dylib") == 18
    assert llvm_version("C:\\Program Files\\LLVM\\bin\\LLVM-C.dll") is None
    assert find_libllvm(["/opt/homebrew/Cellar/llvm/19.1.7/lib/libLLVM.dylib",
                         "/opt/homebrew/Cellar/llvm@15/15.0.7/lib/libLLVM.dylib"]).endswith("19.1.7/lib/libLLVM.dylib")
    assert set(LLVM_GLOBS) == set(LLVM_FIX) == {"linux", "darwin", "win32"}
