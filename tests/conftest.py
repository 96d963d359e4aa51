"""Shared test fixtures: offline hub access, one torch thread for tiny models, the tiny model and CLIP
folders, a free port, a Hugging Face cache holding the tiny model under the paper's model id. Shared
shapes are in shapes.py."""
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ["HF_HUB_OFFLINE"] = "1"  # before any test module imports diffusers or transformers
os.environ["TRANSFORMERS_OFFLINE"] = "1"

REPO = Path(__file__).resolve().parents[1]
REVISION = "1" * 40  # the commit a test cache's refs/main names


@pytest.fixture(autouse=True)
def one_thread():
    """Every test's runs are far too small to share out: with two threads on a busy 2-core machine,
    OpenMP's spinning made one tiny UNet pass 300x slower (1.7 s against 6 ms), and a 32 px fit's
    200 iterations 59 s against 17 s. Runs record the count they ran with (runs.folder.torch_threads),
    so a TOML still reproduces its brush; a test of other counts sets them itself."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    """A folder written by scripts/make_tiny_model.py (seed 0), loaded through the real loader."""
    folder = tmp_path_factory.mktemp("model") / "tiny"
    subprocess.run([sys.executable, str(REPO / "scripts" / "make_tiny_model.py"), str(folder)],
                   check=True, cwd=REPO, capture_output=True)
    return folder


@pytest.fixture(scope="session")
def clip_folder(tmp_path_factory):
    """The tiny CLIP saved as a transformers folder, so --clip DIR goes through the real loader."""
    from vdm_mitsuba.clip import tiny_clip

    folder = tmp_path_factory.mktemp("clip")
    clip = tiny_clip(0)
    clip.model.save_pretrained(folder)
    clip.processor.save_pretrained(folder)
    return folder


def put_in_cache(folder: Path, cache: Path, model: str) -> Path:
    """``folder``'s files as huggingface_hub caches a download of ``model``: blobs named by their
    SHA256, snapshots/REV/... symlinks to them, refs/main naming REV. Returns the repo folder."""
    repo = cache / f"models--{model.replace('/', '--')}"
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            data = path.read_bytes()
            blob = repo / "blobs" / hashlib.sha256(data).hexdigest()
            blob.parent.mkdir(parents=True, exist_ok=True)
            blob.write_bytes(data)
            link = repo / "snapshots" / REVISION / path.relative_to(folder)
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(os.path.relpath(blob, link.parent))
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(REVISION)
    return repo


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def paper_cache(tiny_model, tmp_path, monkeypatch):
    """HF cache in tmp_path with the tiny model under the default id, and its UNet's hash taken
    for the original's. Returns the repo folder."""
    from huggingface_hub import constants

    from vdm_mitsuba import diffusion
    from vdm_mitsuba.diffusion import DEFAULT_MODEL, ORIGINAL_UNET

    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path))
    monkeypatch.setattr(diffusion, "ORIGINAL_UNET_SHA256", sha256(tiny_model / ORIGINAL_UNET))
    return put_in_cache(tiny_model, tmp_path, DEFAULT_MODEL)
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")  # a function, no state: module-scoped servers use it too
def free_port():
    """``free_port()``: a TCP port on 127.0.0.1 that nothing listens on now (a Ray head, a studio
    server); call it again for another."""
    return _free_port
