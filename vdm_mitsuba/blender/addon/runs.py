"""Background runs of the vdm-mitsuba CLI, polled from Blender's main thread: a run (``Run``,
which uses no bpy), and this Blender's list of them with the timer that moves them on (the end of
this file).

A run is a folder of its own and a list of CLI commands run one after the other in a subprocess
(``fit``, then ``generate --init``, then ``export``, say): Blender's own Python
(``sys.executable``) running ``-P -m vdm_mitsuba.cli`` on the wheels the extension carries, which
Blender installed beside its add-ons; the text commands (built.json's ``text_commands``) with
the vdm-mitsuba of the artist's text guidance environment (its Preferences) instead
(``command_line``). A crash of a command is its run's failure, never Blender's. Its record
RUN/run.json holds the commands, the step it is at, its state, the labels of the fields that
made it and what it makes when it ends, so a Blender started again finds it (``load_runs``).
Blender never waits on it: a timer (or an operator's ``wait=True`` loop, the same path to its
end) calls ``poll``, which starts the next command when one ends and hands the run to
``finish`` (in Blender's main thread) when the last has succeeded.

A command that runs into a run folder (``generate`` and ``fit`` with ``--out OUT.exr``) says
where it stands in OUT.status.json (vdm_mitsuba.jobs.recorded): state, iteration, total, loss,
the latest snapshot, the checkpoint, and the reason when it failed; a stop file OUT.stop asks
it to stop after its iteration with its checkpoint saved, from this Blender or another, on any
system (built.json names both files). A command refused on bad input writes the error's fields
to RUN/error.json (``--error-json``); the add-on words them with its own fields' labels
(wording.py). Resume runs the stopped command again, with ``--resume`` when its status names a
checkpoint, and the commands after it.
"""
import errno
import importlib.util
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import bpy

from .folders import preferences, runs_folder
from .retry import replace
from .scene import finish
from .wording import Words, by_label

BUILT_JSON = Path(__file__).with_name("built.json")  # written by vdm-mitsuba blender-extension
BUILT = json.loads(BUILT_JSON.read_text()) if BUILT_JSON.is_file() else None
RECORD, ERRORS, LOG = "run.json", "error.json", "log.txt"
RUNNING, INTERRUPTED, DONE, FAILED = "running", "interrupted", "done", "failed"  # as a status file says them
# What run.json keeps of a run.
KEPT = ("name", "title", "labels", "steps", "step", "state", "message", "finish", "created")


def cli(command: str, *arguments, **options) -> list:
    """A command line of the CLI: ``command``, its ``arguments``, then each option by keyword under
    the flag built.json names (True: the flag alone; a list: its items after it; None: left out)."""
    flags, line = BUILT["flags"][command], [command, *map(str, arguments)]
    for keyword, value in options.items():
        if value is None or value is False:
            continue
        values = [] if value is True else list(value) if isinstance(value, list | tuple) else [value]
        line += [flags[keyword], *map(str, values)]
    return line


def flag(command: str, keyword: str) -> str:
    """The flag of ``command``'s option ``keyword`` ('' names the CLI's own), as built.json has it."""
    return BUILT["flags"][command][keyword]


class NoGuidance(FileNotFoundError):
    """A text command with no text guidance environment set (Preferences > Add-ons > vdm-mitsuba)."""


def wheels_folder() -> str:
    """The site-packages folder that holds the extension's own vdm_mitsuba wheel (Blender unpacks
    an extension's wheels there and puts it on sys.path when the extension is enabled)."""
    spec = importlib.util.find_spec("vdm_mitsuba")
    if spec is None or not spec.origin:
        raise FileNotFoundError(errno.ENOENT, "the extension's wheels are not installed: install the zip built for "
                                "this platform", "vdm_mitsuba")
    return str(Path(spec.origin).parents[1])


def command_line(step: list, guidance: str, errors: Path) -> tuple[list, dict]:
    """The argument list and environment that run CLI command ``step`` (its name first), its
    refusal's fields written to ``errors`` (--error-json): a text command through ``guidance``, the
    vdm-mitsuba of an environment with vdm-mitsuba[text] (NoGuidance if none is set), the others
    through Blender's own Python on the extension's wheels, which find Blender's numpy and nothing
    of the user's site-packages."""
    options = [flag("", "error_json"), str(errors), *step]
    if step[0] in BUILT["text_commands"]:
        if not guidance:
            raise NoGuidance(errno.ENOENT, "no text guidance environment is set", "")
        env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "PYTHONHOME")}
        return [guidance, *options], env
    env = dict(os.environ, PYTHONPATH=wheels_folder(), PYTHONNOUSERSITE="1")
    if bpy.app.binary_path:  # the application (not the bpy module): blender-library runs it for its bpy
        env["VDM_BLENDER"] = bpy.app.binary_path
    # -P: the run folder (its working folder) is not put on sys.path before the wheels
    return [sys.executable, "-P", "-m", "vdm_mitsuba.cli", *options], env


def alive(pid: int) -> bool:
    """Whether process ``pid`` of this machine still runs (Windows has no signal 0 to ask with)."""
    if sys.platform == "win32":
        import ctypes

        handle = ctypes.windll.kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        code = ctypes.c_ulong()
        ctypes.windll.kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        ctypes.windll.kernel32.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's: it runs
        pass
    return True


def clock(seconds: float) -> str:
    """``seconds`` as a progress bar writes a time: MM:SS, or H:MM:SS from an hour."""
    minutes, second = divmod(int(round(seconds)), 60)
    hours, minute = divmod(minutes, 60)
    return f"{hours}:{minute:02d}:{second:02d}" if hours else f"{minute:02d}:{second:02d}"


class Run:
    """Commands ``steps`` (the CLI's argument lists) run in order in ``folder``.

    title: what made it (an operator's label), heading its messages.  labels: the names of
    that operator's fields by keyword, to word the CLI's errors with.  finish: what the run
    makes when it ends, as data (the add-on's operators know each kind); None for a run kept
    nowhere (a prompt check), which has no record.
    """

    def __init__(self, name: str, folder, steps: list, title: str = "", labels: dict | None = None,
                 finish: dict | None = None):
        self.name, self.folder, self.steps = name, Path(folder), [list(s) for s in steps]
        self.title, self.labels, self.finish = title, dict(labels or {}), finish
        self.step, self.state, self.message, self.created = 0, RUNNING, "", time.time()
        self.reason = ""  # a failed command's error, worded with ``labels`` (``message`` heads it with ``title``)
        self.guidance, self.process, self.cancelling, self.seen = "", None, False, None

    # --- the record ------------------------------------------------------------------------

    def save(self) -> None:
        """RUN/run.json, written whole (atomically) as the run moves on; a run without a finish keeps none."""
        if self.finish is None or not self.folder.is_dir():
            return
        temporary = self.folder / f".{RECORD}"
        temporary.write_text(json.dumps({key: getattr(self, key) for key in KEPT}, indent=1))
        replace(temporary, self.folder / RECORD)

    @classmethod
    def load(cls, folder: Path) -> "Run":
        """The run recorded in ``folder``, as it stands now: one that was running when its
        Blender closed is still running (its command goes on) or stopped, as its status says."""
        record = json.loads((folder / RECORD).read_text())
        run = cls(record["name"], folder, record["steps"], record["title"], record["labels"], record["finish"])
        run.step, run.state, run.message, run.created = record["step"], record["state"], record["message"], \
            record["created"]
        return run

    # --- the files of the current command ----------------------------------------------------

    def output(self, step: int | None = None) -> Path | None:
        """The --out file of command ``step`` (default the current one)."""
        args = self.steps[self.step if step is None else step]
        out = BUILT["flags"][args[0]].get("out")  # prompt-weights has none
        return self.folder / args[args.index(out) + 1] if out in args else None

    def status(self, step: int | None = None) -> dict | None:
        """The status file of command ``step`` (default the current one), if it writes one."""
        out = self.output(step)
        try:
            return json.loads(out.with_suffix(BUILT["run_files"]["status"]).read_text()) if out else None
        except (OSError, ValueError):
            return None

    def stop_file(self) -> Path | None:
        out = self.output()
        return None if out is None else out.with_suffix(BUILT["run_files"]["stop"])

    def checkpoint(self) -> Path | None:
        """The checkpoint the current command's status names, if it is there."""
        status = self.status()
        path = Path(status["checkpoint"]) if status and status.get("checkpoint") else None
        return path if path is not None and path.is_file() else None

    def snapshot(self) -> Path | None:
        """The newest snapshot of views of the latest command so far that wrote one (its status says)."""
        for step in range(self.step, -1, -1):
            status = self.status(step)
            if status and status.get("snapshot_views"):
                return Path(status["snapshot_views"])
        return None

    @property
    def log(self) -> Path:
        return self.folder / LOG

    # --- running -------------------------------------------------------------------------------

    def start(self, guidance: str) -> "Run":
        """Starts the current command (a text command through ``guidance``, the text guidance's
        vdm-mitsuba); a command that cannot start raises OSError (NoGuidance without ``guidance``)."""
        self.guidance, self.state, self.message, self.cancelling = guidance, RUNNING, "", False
        self._launch()
        return self

    def _launch(self):
        (self.folder / ERRORS).unlink(missing_ok=True)
        stop = self.stop_file()
        if stop is not None:
            stop.unlink(missing_ok=True)  # an earlier stop request was this run's, and it is answered
        self.seen = None
        with open(self.log, "ab") as log:
            try:
                argv, env = command_line(self.steps[self.step], self.guidance, self.folder / ERRORS)
                # Ctrl-C in Blender's terminal is not the command's: a session (POSIX) or process group of its own
                apart = ({"creationflags": subprocess.CREATE_NEW_PROCESS_GROUP} if sys.platform == "win32"
                         else {"start_new_session": True})
                self.process = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                                cwd=self.folder, env=env, **apart)
            except OSError:
                if self.checkpoint() is None:  # a resumed run keeps its folder for another try
                    self._discard()
                raise
        self.save()

    def poll(self, finish) -> bool:
        """Moves the run on, calling ``finish(run)`` when its last command has succeeded (an
        exception there fails the run with its line); False once it has ended (done, failed,
        interrupted)."""
        if self.state != RUNNING:
            return False
        status = self.status()
        if self.cancelling and status is not None and status["state"] == RUNNING:
            self.stop_file().touch()  # its command has started: ask it
        if self.process is None:  # started by a Blender before this one: its status says how it stands
            return self._detached(status, finish)
        code = self.process.poll()
        if code is None:
            return True
        self.process = None
        return self._ended(code, status, finish)

    def _detached(self, status: dict | None, finish) -> bool:
        state = status["state"] if status is not None else None
        if state == RUNNING and (status["host"] != socket.gethostname() or alive(status["pid"])):
            return True
        if state in (DONE, FAILED, INTERRUPTED):
            return self._ended(0 if state == DONE else 1, status, finish)
        return self._end(INTERRUPTED, self._stopped(status["iteration"] if status else None, "when Blender closed"))

    def _ended(self, code: int, status: dict | None, finish) -> bool:
        if code == 0 and self.cancelling and self.step + 1 < len(self.steps):
            self.step += 1  # stopped between commands: Resume starts the next
            return self._end(INTERRUPTED, self._stopped(None, "between its commands"))
        if code == 0 and self.step + 1 < len(self.steps):
            self.step += 1
            self._launch()
            return True
        if code == 0:
            try:
                finish(self)
            except Exception as err:  # a brush that could not be made is a failed run, with its reason
                return self._end(FAILED, f"{self.title}: {str(err).strip().splitlines()[-1]}")
            return self._end(DONE, "")
        if status is not None and status["state"] == INTERRUPTED:
            return self._end(INTERRUPTED, self._stopped(status["iteration"]))
        reason = self._reason(status)
        if reason is not None:
            self.reason = reason
            return self._end(FAILED, f"{self.title}: {reason}")
        if self.cancelling:
            return self._end(INTERRUPTED, self._stopped(None))
        return self._end(FAILED, self.last_line() or f"{self.steps[self.step][0]} stopped (exit status {code})")

    def _reason(self, status: dict | None) -> str | None:
        """Why the command failed, worded with this run's labels: its error file, else its status's reason."""
        try:
            fields = json.loads((self.folder / ERRORS).read_text())
        except (OSError, ValueError):
            fields = status.get("reason") if status else None
        if not fields:
            return None
        if "words" not in fields:  # a crash: its line as it is
            return fields["message"]
        return Words.from_fields(fields["words"]).worded(by_label(self.labels))

    def _stopped(self, iteration: int | None, when: str = "") -> str:
        at = f" at iteration {iteration}" if iteration is not None else ""
        kept = "checkpoint kept: Resume continues" if self.checkpoint() else "Resume runs it again"
        return f"stopped{at}{' ' + when if when else ''}; {kept}"

    def _end(self, state: str, message: str) -> bool:
        self.state, self.message, self.process = state, message, None
        if state == FAILED and self.checkpoint() is None:
            self._discard()  # nothing half-written is left behind
            self.message = message.replace(f"{self.folder}{os.sep}", "")  # its files named as the artist knows them
        self.save()
        return False

    def _discard(self):
        shutil.rmtree(self.folder, ignore_errors=True)

    def cancel(self) -> None:
        """Asks the run to stop: the command under way through its stop file once it runs into
        its run folder (it saves its checkpoint and exits), else after the command."""
        if self.state != RUNNING:
            return
        self.cancelling = True
        status = self.status()
        if status is not None and status["state"] == RUNNING:
            self.stop_file().touch()

    def resume(self, guidance: str) -> "Run":
        """Runs the stopped command again, with --resume when its checkpoint is there, then the commands after it."""
        args = self.steps[self.step]
        resume = BUILT["flags"][args[0]].get("resume")
        if resume in args:
            args.remove(resume)
        if resume is not None and self.checkpoint() is not None:
            args.append(resume)
        return self.start(guidance)

    def clear(self) -> None:
        """Removes a run that is not running, its folder and checkpoint with it."""
        if self.state != RUNNING:
            self._discard()

    def last_line(self) -> str:
        text = self.log.read_text(errors="replace") if self.log.is_file() else ""
        lines = [line.strip() for line in text.replace("\r", "\n").split("\n") if line.strip()]
        return lines[-1] if lines else ""

    def line(self) -> str:
        """One line for the panel and the status bar."""
        if self.state != RUNNING:
            return f"{self.name}: {self.state}" + (f": {self.message}" if self.message else "")
        command, status = self.steps[self.step][0], self.status()
        if status is None or status["state"] != RUNNING or not status["iteration"]:
            return f"{self.name}: {command} starting"
        iteration, total, now = status["iteration"], status["total"], time.monotonic()
        self.seen = self.seen or (iteration, now)
        done, seconds = iteration - self.seen[0], now - self.seen[1]
        eta = f", ETA {clock((total - iteration) * seconds / done)}" if done > 0 else ""
        return f"{self.name}: {command} {iteration}/{total}, loss {status['loss']:.4g}{eta}"

    @property
    def iteration(self) -> int:
        status = self.status()
        return status["iteration"] if status else 0


def load_runs(folder: Path) -> list:
    """The runs recorded under ``folder``, oldest first."""
    found = []
    for record in folder.glob(f"*/{RECORD}"):
        try:
            found.append(Run.load(record.parent))
        except (OSError, ValueError, KeyError):
            continue  # a record half gone: not a run to offer
    return sorted(found, key=lambda run: run.created)


# --- this Blender's runs, and the timer that moves them on ------------------------------------

RUNS = []  # every run of the runs folder, this session's and earlier ones, oldest first
LOADED = []  # the runs folder RUNS were read from


def guidance() -> str:
    """The text guidance's vdm-mitsuba that Preferences name, as an absolute path; '' for none."""
    chosen_path = preferences().guidance
    return bpy.path.abspath(chosen_path) if chosen_path else ""


def known_runs() -> list:
    """RUNS, read from the runs folder the first time it is asked for (a Blender started again
    finds the runs its last session left: running, stopped, done)."""
    folder = runs_folder()
    if LOADED != [folder]:
        RUNS[:] = load_runs(folder)
        LOADED[:] = [folder]
        for run in RUNS:  # one still going may have commands left to start
            run.guidance = guidance()
        if any(run.state == RUNNING for run in RUNS):
            watch()
    return RUNS


def watch() -> None:
    """Starts the timer, unless it runs."""
    if not bpy.app.timers.is_registered(poll_runs):
        bpy.app.timers.register(poll_runs, first_interval=0.5)


def poll_runs():
    """Moves every running run on; a timer while any runs (Blender calls it; tests call it themselves)."""
    running = [run for run in known_runs() if run.poll(finish)]
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type in ("VIEW_3D", "STATUSBAR"):
                area.tag_redraw()
    workspace = bpy.context.workspace
    if workspace is not None:
        workspace.status_text_set(running[-1].line() if running else None)
    return 0.5 if running else None


def latest(state: str | None = None):
    return next((run for run in reversed(known_runs()) if state is None or run.state == state), None)


def chosen(folder: str, state: str):
    """The run in RUNS/``folder`` (the latest in ``state`` when no folder is named)."""
    if not folder:
        return latest(state)
    return next((run for run in known_runs() if run.folder.name == folder and run.state == state), None)
