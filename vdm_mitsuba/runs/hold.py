"""One run per output: a run holds OUT while it runs, through the hold file OUT.hold beside it.

The hold is the OS's lock on that file (``flock`` on POSIX, ``msvcrt.locking`` on Windows), taken
without waiting: the OS gives it to one process at a time and takes it back when that process
ends, however it ends, so a run killed with SIGKILL leaves a hold file that the next run takes
over. The file says who holds OUT (pid, host, since when, as JSON) for the run that is refused. A
hold file naming another host is not taken over: a network file system may not carry the lock
across hosts, so that run may still be going.

    with hold(Path("out/horn.exr")):   # Held (an InputError) when another run holds it
        ...                            # write the brush, its snapshots, checkpoint and status

A hold is re-entrant in the thread that took it (the API holds OUT around a recorded run, which
holds it around the job); another thread of the same process is refused as another process is.
"""
import contextlib
import datetime
import json
import os
import socket
import threading
import time
from pathlib import Path
from typing import NamedTuple

from ..errors import InputError, say
from ..exchange.atomic import new_folder
from ..wording import Words, bare

HOLD_SUFFIX = ".hold"
WINDOWS_LOCK_AT = 1 << 20  # Windows locks block reads of the bytes they cover: one byte far past the text
READ_WAIT = 1.0  # seconds a refused run waits for the holder to finish writing who it is


class Holder(NamedTuple):
    """Who holds an output: a process on a host, since when (UTC, ISO 8601)."""

    pid: int
    host: str
    since: str

    def line(self) -> str:
        return f"pid {self.pid} on {self.host} since {self.since}"


class Held(InputError):
    """The output is held by another run (``holder``: a Holder, or None when its file names none yet)."""


def hold_path(out) -> Path:
    """The hold file of output ``out``: OUT.hold beside it."""
    return Path(out).with_suffix(HOLD_SUFFIX)


_HELD: dict[str, list] = {}  # this process's holds: hold file -> [thread id, depth]
_HELD_LOCK = threading.Lock()


@contextlib.contextmanager
def hold(out):
    """Holds output ``out`` for the block (see the module); raises Held when another run holds it."""
    path = hold_path(out)
    key = os.path.abspath(path)
    with _HELD_LOCK:
        mine = _HELD.get(key)
        again = mine is not None and mine[0] == threading.get_ident()
        if again:
            mine[1] += 1
    if again:
        try:
            yield
        finally:
            with _HELD_LOCK:
                mine[1] -= 1
        return
    made = new_folder(path)  # the hold makes the folders it lies in; a run that wrote nothing leaves none
    fd = _take(path, Path(out))
    with _HELD_LOCK:
        _HELD[key] = [threading.get_ident(), 1]
    try:
        yield
    finally:
        with _HELD_LOCK:
            del _HELD[key]
        _release(path, fd)
        if made is not None:
            _remove_empty(path.parent, made)


def _take(path: Path, out: Path) -> int:
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_BINARY", 0), 0o666)
        if not _lock(fd):
            holder = _read_holder(fd, wait=READ_WAIT)
            os.close(fd)
            raise Held(_refusal(out, path, holder), value=str(out))
        if _same_file(fd, path):
            break
        os.close(fd)  # its holder released and removed it between our open and our lock: again
    previous = _read_holder(fd)
    if previous is not None and previous.host != socket.gethostname():
        _unlock(fd)
        os.close(fd)
        raise Held(_refusal(out, path, previous, f" (another host: if that run is gone, delete {path})"),
                   value=str(out))
    me = Holder(os.getpid(), socket.gethostname(),
                datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds").replace("+00:00", "Z"))
    os.lseek(fd, 0, os.SEEK_SET)
    os.ftruncate(fd, 0)
    os.write(fd, json.dumps({"out": str(out), **me._asdict()}).encode())
    if previous is not None and previous.pid != me.pid:
        say(f"{out}: took over its hold from {previous.line()}, a run that is gone")
    return fd


def _refusal(out: Path, path: Path, holder: Holder | None, after: str = "") -> Words:
    who = f"the run of {holder.line()}" if holder is not None else f"another run (its {path} names none yet)"
    return Words(f"{out}: held by {who}{after}; choose another ", bare("out"), " or stop that run")


def _release(path: Path, fd: int) -> None:
    if os.name == "nt":  # an open file cannot be removed there: unlock and close first
        _unlock(fd)
        os.close(fd)
        with contextlib.suppress(OSError):  # another run opened it meanwhile and now holds it
            path.unlink()
        return
    with contextlib.suppress(OSError):
        path.unlink()  # still locked: a run that opened it meanwhile sees it gone (_same_file) and opens anew
    os.close(fd)


def _remove_empty(folder: Path, outermost: Path) -> None:
    """Removes ``folder`` and its parents up to ``outermost`` while they are empty."""
    while True:
        try:
            folder.rmdir()
        except OSError:  # not empty: the run wrote into it, or another run holds something there
            return
        if folder == outermost:
            return
        folder = folder.parent


def _read_holder(fd: int, wait: float = 0.0) -> Holder | None:
    """The holder the file names, or None; waits up to ``wait`` s for a holder that is writing it."""
    end = time.monotonic() + wait
    while True:
        os.lseek(fd, 0, os.SEEK_SET)
        try:
            fields = json.loads(os.read(fd, 4096))
            return Holder(int(fields["pid"]), str(fields["host"]), str(fields["since"]))
        except (ValueError, KeyError, TypeError):
            if time.monotonic() >= end:
                return None
            time.sleep(0.05)


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


if os.name == "nt":
    import msvcrt

    def _lock(fd: int) -> bool:
        os.lseek(fd, WINDOWS_LOCK_AT, os.SEEK_SET)
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True

    def _unlock(fd: int) -> None:
        os.lseek(fd, WINDOWS_LOCK_AT, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)
else:
    import fcntl

    def _lock(fd: int) -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        return True

    def _unlock(fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_UN)
