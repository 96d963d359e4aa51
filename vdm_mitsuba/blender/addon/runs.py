"""Background runs of the vdm-mitsuba CLI, polled from Blender's main thread; no bpy here.

A run is a folder of its own and a list of CLI commands run one after the other in a subprocess
(``fit``, then ``generate --init``, then ``export``, say). Blender never waits on it: a timer (or
an operator's ``wait=True`` loop, the same path to its end) calls ``poll``, which starts the next
command when one ends and calls ``finish`` in Blender's main thread when the last has succeeded.

Progress comes from the CLI's output, sent to RUN/log.txt: the last ``12/400 [00:03<01:40, ...,
loss=0.0123, ...]`` of the progress bar that generate and fit print each iteration. That is
robust where the files are not: snapshots and checkpoints appear only every --snapshot-every
iterations, while the bar is redrawn every iteration by every run, and the same log holds the
CLI's one-line error for the report when a command fails. Cancel is SIGINT, on which the CLI
finishes its iteration and saves OUT.checkpoint.npz; Resume runs that command again with
--resume (the CLI checks the checkpoint's config) and the commands after it.
"""
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

BAR = re.compile(r"(\d+)/(\d+) \[[^<\]]*<([^,\]]*)(?:[^\]]*?loss=([^,\]]+))?")


class Run:
    """Commands ``steps`` (argument lists for the executable) run in order in ``folder``."""

    def __init__(self, name: str, folder, steps: list, finish=None):
        self.name, self.folder, self.steps, self.finish = name, Path(folder), [list(s) for s in steps], finish
        self.executable, self.process, self.step = None, None, 0
        self.state, self.message, self.cancelling = "running", "", False
        self.iteration = self.total = 0
        self.loss = self.eta = None

    @property
    def log(self) -> Path:
        return self.folder / "log.txt"

    def start(self, executable: str) -> "Run":
        """Starts the first command; a missing executable or one that cannot start raises OSError."""
        self.executable = executable
        self.state, self.message, self.cancelling = "running", "", False
        self._launch()
        return self

    def _launch(self):
        self.offset = self.log.stat().st_size if self.log.is_file() else 0  # this command's output starts here
        self.iteration = self.total = 0
        with open(self.log, "ab") as log:
            try:
                self.process = subprocess.Popen([self.executable, *self.steps[self.step]], stdout=log,
                                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=self.folder,
                                                start_new_session=True)  # Ctrl-C in Blender's terminal is not ours
            except OSError:
                if self.checkpoint() is None:  # a resumed run keeps its folder for another try
                    self._discard()
                raise

    def poll(self) -> bool:
        """Reads the progress and moves the run on; False once it has ended (done, failed, cancelled)."""
        if self.state != "running":
            return False
        self._read_progress()
        code = self.process.poll()
        if code is None:
            return True
        if code == 0 and self.step + 1 < len(self.steps):
            self.step += 1
            self._launch()
            return True
        if code == 0:
            try:
                self.finish(self)
            except Exception as err:  # a brush that could not be made is a failed run, with its reason
                return self._end("failed", str(err).strip().splitlines()[-1])
            return self._end("done", "")
        if self.cancelling and self.checkpoint() is not None:
            return self._end("cancelled", f"cancelled at iteration {self.iteration}; checkpoint kept: Resume continues")
        return self._end("failed", self.last_line() or f"{self.steps[self.step][0]} stopped (exit status {code})")

    def _end(self, state: str, message: str) -> bool:
        self.state, self.message, self.process = state, message, None
        if state == "failed" and self.checkpoint() is None:
            self._discard()  # nothing half-written is left behind
            self.message = message.replace(f"{self.folder}{os.sep}", "")  # its files named as the artist knows them
        return False

    def _discard(self):
        shutil.rmtree(self.folder, ignore_errors=True)

    def cancel(self) -> None:
        """Asks the running command to stop (SIGINT: the CLI saves its checkpoint and exits)."""
        if self.state == "running" and self.process is not None:
            self.cancelling = True
            os.kill(self.process.pid, signal.SIGINT)

    def resume(self, executable: str) -> "Run":
        """Runs the cancelled command again with --resume, then the commands after it."""
        if "--resume" not in self.steps[self.step]:
            self.steps[self.step].append("--resume")
        return self.start(executable)

    def output(self, step: int | None = None) -> Path | None:
        """The --out file of command ``step`` (default the current one)."""
        args = self.steps[self.step if step is None else step]
        return self.folder / args[args.index("--out") + 1] if "--out" in args else None

    def checkpoint(self) -> Path | None:
        out = self.output()
        path = out.with_suffix(".checkpoint.npz") if out is not None else None
        return path if path is not None and path.is_file() else None

    def snapshot(self) -> Path | None:
        """The newest snapshot PNG of the latest command so far that wrote one."""
        for step in range(self.step, -1, -1):
            out = self.output(step)
            found = sorted(out.parent.glob(f"{out.stem}_snapshots/iter_*.png")) if out is not None else []
            if found:
                return found[-1]
        return None

    def last_line(self) -> str:
        text = self.log.read_text(errors="replace") if self.log.is_file() else ""
        lines = [line.strip() for line in re.split(r"[\r\n]", text) if line.strip()]
        return lines[-1] if lines else ""

    def _read_progress(self):
        if not self.log.is_file():
            return
        with open(self.log, "rb") as log:
            log.seek(max(self.offset, log.seek(0, 2) - 4096))  # the bar's last redraw is near the end
            tail = log.read().decode(errors="replace")
        bars = BAR.findall(tail)
        if bars:
            iteration, total, eta, loss = bars[-1]
            self.iteration, self.total, self.eta, self.loss = int(iteration), int(total), eta, loss or None

    def status(self) -> str:
        """One line for the panel and the status bar."""
        if self.state != "running":
            return f"{self.name}: {self.state}" + (f": {self.message}" if self.message else "")
        command = self.steps[self.step][0]
        if not self.total:
            return f"{self.name}: {command} starting"
        loss = f", loss {self.loss}" if self.loss else ""
        return f"{self.name}: {command} {self.iteration}/{self.total}{loss}, ETA {self.eta}"
