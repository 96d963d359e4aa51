"""Where model weights come from: a local folder, or a hub id's copy in the local Hugging Face
cache, else one short download try (none when HF_HUB_OFFLINE is set). A missing model fails in
seconds with instructions, never after minutes of retries. Also: a cached file's SHA256, hashed
once and remembered, and the hub's SHA256 of a file before it is downloaded."""
import hashlib
import json
import os
import re
from pathlib import Path

from .errors import InputError
from .wording import Words, hint, named

HUB_ID = re.compile(r"[\w][\w.-]*/[\w.-]+")
SHA256 = re.compile(r"[0-9a-f]{64}")
# In a cached repo's folder (models--owner--name/, beside refs/ and snapshots/, which
# huggingface_hub's cache scan reads alone): {real path of a blob: [size, mtime_ns, sha256]}.
CHECKS = "vdm-mitsuba-sha256.json"


def download_hint(model: str, keyword: str) -> Words:
    return Words(f"download it on a machine with network (hf download {model} --local-dir DIR), copy DIR here "
                 "and pass ", hint(keyword, "DIR"))


def hub_cache() -> Path:
    """The Hugging Face cache folder (HF_HUB_CACHE, else HF_HOME/hub, else ~/.cache/huggingface/hub)."""
    from huggingface_hub import constants

    return Path(constants.HF_HUB_CACHE)


def cache_folder(model: str) -> Path:
    """Where the cache keeps hub id ``model`` (models--owner--name), whether it is there or not."""
    return hub_cache() / f"models--{model.replace('/', '--')}"


def cached_copy(model: str, files: list[str]) -> Path | None:
    """The snapshot folder of hub id ``model`` in the local cache, or None (no network used)."""
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import HFValidationError, LocalEntryNotFoundError

    try:
        return Path(snapshot_download(model, local_files_only=True, allow_patterns=files))
    except (LocalEntryNotFoundError, HFValidationError):
        return None


def download(model: str, keyword: str, files: list[str], advice: Words, before=None) -> Path:
    """Fetches ``files`` of hub id ``model`` (given as API ``keyword``) with one short try and
    returns the snapshot folder.

    before: called first, online (the hub's metadata may be checked there); its InputError passes.
    """
    from huggingface_hub import constants, snapshot_download

    if constants.HF_HUB_OFFLINE:
        raise InputError(Words(named(keyword, model), ": not a local folder and not in the local Hugging Face "
                               "cache (HF_HUB_OFFLINE is set); ", advice))
    try:
        if before is not None:
            before()
        return Path(snapshot_download(model, allow_patterns=files, etag_timeout=5))
    except InputError:
        raise
    except Exception as error:  # no network, no such repo, no access: all end the same way
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise InputError(Words(named(keyword, model), ": not in the local Hugging Face cache and the download "
                               f"failed ({reason}); ", advice)) from None


def resolve_model(model: str, keyword: str, files: list[str], expected: str, advice: Words | str = "") -> Path:
    """The folder holding ``model`` (a folder, or a hub id whose ``files`` patterns are fetched).

    keyword: the API keyword that named it (for messages).  expected: what a folder should be.
    advice: more advice after the download instructions.
    """
    path = Path(model).expanduser()
    if path.is_dir():
        return path
    if path.exists():
        raise InputError(Words(named(keyword, model), f": expected {expected} or a hub id, got a file"))
    if not HUB_ID.fullmatch(model):
        raise InputError(Words(named(keyword, model), ": no such folder, and not a hub id of the form owner/name"))
    return cached_copy(model, files) or download(model, keyword, files, Words(download_hint(model, keyword), advice))


def hub_sha256(model: str, filename: str) -> str | None:
    """The SHA256 the hub gives for ``filename`` of ``model`` before any download (an LFS file's
    ETag is its SHA256, the name the cache gives its blob), or None for a file kept in git itself.
    One HEAD request of at most 5 s (the hub client's own calls have no timeout); errors pass."""
    from huggingface_hub import get_hf_file_metadata, hf_hub_url

    etag = get_hf_file_metadata(hf_hub_url(model, filename), timeout=5).etag
    return etag if etag and SHA256.fullmatch(etag) else None


def _key(path: Path) -> tuple[str, list[int]]:
    real = Path(os.path.realpath(path))
    stat = real.stat()
    return str(real), [stat.st_size, stat.st_mtime_ns]


def _read_checks(record: Path) -> dict:
    try:
        return json.loads(record.read_text())
    except (OSError, ValueError):
        return {}


def remembered_sha256(path: Path, record: Path) -> str | None:
    """The SHA256 ``record`` holds for the file at ``path`` as it is now (same size and mtime), or None."""
    name, stamp = _key(path)
    entry = _read_checks(record).get(name)
    return entry[2] if isinstance(entry, list) and entry[:2] == stamp else None


def sha256_once(path: Path, record: Path) -> tuple[str, bool]:
    """The SHA256 of the file at ``path`` and whether it was remembered, not hashed now.

    The cache names an LFS blob by the SHA256 the hub announced, but huggingface_hub does not
    hash what it wrote (nor a cache copied by hand), so the bytes are hashed, once: the result
    is kept in ``record`` under the blob's real path, size and mtime; a file that changes since
    is hashed again. A record that cannot be written costs a hash per run, nothing else.
    """
    remembered = remembered_sha256(path, record)
    if remembered is not None:
        return remembered, True
    name, stamp = _key(path)
    with open(path, "rb") as file:
        digest = hashlib.file_digest(file, "sha256").hexdigest()
    checks = _read_checks(record)
    checks[name] = [*stamp, digest]
    from .exchange.atomic import atomic_path

    try:
        with atomic_path(record) as temporary:
            Path(temporary).write_text(json.dumps(checks, indent=1))
    except OSError:
        pass
    return digest, False


def quiet_loading() -> None:
    """Weight-loading bars and optional-backend notices are noise on an artist's terminal; the
    environment switches come too late when some module imported these libraries first."""
    import diffusers.utils.logging
    import transformers.utils.logging

    for library in (diffusers.utils.logging, transformers.utils.logging):
        library.set_verbosity_error()
        library.disable_progress_bar()
