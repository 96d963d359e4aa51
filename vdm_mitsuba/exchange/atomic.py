"""Output paths checked before a run and files replaced whole: a crash, Ctrl-C or a full disk never
leaves a half-written file, and a write the OS refuses is one line naming the file and the reason."""
import contextlib
import errno
import os
import tempfile
from pathlib import Path

from ..errors import InputError, WriteFailed
from .retry import replace


def check_output_path(path) -> Path:
    """``path`` as a Path whose folder exists or can be made (``atomic_path`` makes it); raises
    InputError when it is a folder, a part of it is a file or the nearest folder that exists is not
    writable."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: expected a file to write, found a folder ({os.strerror(errno.EISDIR)})",
                         value=str(path))
    return _check_parents(path)


def check_output_folder(path) -> Path:
    """``path`` as a Path of an output folder (a batch's, the extension's zips'): one that exists, or
    one that can be made; InputError as ``check_output_path``'s for its parents. A file at ``path``
    is for the caller to word."""
    path = Path(path)
    return path if path.is_dir() else _check_parents(path)


def _check_parents(path: Path) -> Path:
    existing = next(p for p in path.parents if p.exists())
    if not existing.is_dir():
        raise InputError(f"{path}: {existing} is a file, not a folder")
    folder = new_folder(path)
    if folder is not None and not os.access(existing, os.W_OK):
        raise InputError(f"{path}: cannot make the folder {folder} in {existing} (not writable)")
    return path


def new_folder(path) -> Path | None:
    """The outermost folder of output ``path`` that does not exist yet (writing makes it), or None."""
    missing = [p for p in Path(path).parents if not p.exists()]
    return missing[-1] if missing else None


@contextlib.contextmanager
def atomic_path(path):
    """Yields a temporary path beside ``path`` that replaces it only if the block finishes.

    A crash or Ctrl-C inside the block leaves neither a half-written file nor the temporary one;
    an OSError (a full disk, a missing permission) is raised as WriteFailed naming ``path``.
    """
    path = check_output_path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would hide the result from other users
        yield Path(tmp)
        replace(tmp, path)  # retried while Windows refuses: another process has the file open
    except OSError as err:
        raise WriteFailed.of(path, err.strerror or str(err)) from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.remove(tmp)
