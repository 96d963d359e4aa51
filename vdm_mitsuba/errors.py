"""The errors users see, and how a command reports them: one line each, and an exit status.

An InputError is data before it is words (Click's ``BadParameter``, pydantic's ``loc`` and
``input``): the keyword it names, the value given, what was expected, the hints, and the line
as ``Words`` (vdm_mitsuba.wording), which each door words with its own names: ``str(err)`` the
API's keywords, ``err.worded(flag_names(parser))`` a command line's flags, ``by_label`` a form's
labels, ``err.fields()`` the JSON the Blender add-on words with its own.
"""
import contextlib
import contextvars
import sys
from pathlib import Path
from typing import Callable

from .wording import ABSENT, BARE, HINT, Named, Namer, Words, setting


class InputError(ValueError):
    """Bad user input (a file, a keyword, a config field). The CLI prints it as one line.

    message : the line, a str or Words (then each door names its keywords its own way).
    keyword : the API keyword it is about (default: the first keyword the Words name, not a hint).
    value, expected: the value given and what was expected, where the message has them.
    hints   : the keywords it suggests giving (Named, form HINT), from the Words.
    """

    def __init__(self, message: str, keyword: str | None = None, *, value=ABSENT, expected: str | None = None):
        words = message if isinstance(message, Words) else Words(message)
        super().__init__(str(words))
        lead = next((part for part in words.named() if part.form != HINT), None)
        self.words = words
        self.keyword = keyword if keyword is not None or lead is None else lead.keyword
        value = lead.value if value is ABSENT and lead is not None else value
        self.value = None if value is ABSENT else value
        self.expected = expected
        self.hints = tuple(part for part in words.named() if part.form == HINT)

    @classmethod
    def bad_value(cls, keyword: str, value, expected: str, text: str | None = None) -> "InputError":
        """``keyword = value: expected ...`` (the value as Python writes it unless ``text`` says how)."""
        return cls(Words(setting(keyword, value, text), ": expected ", expected), expected=expected)

    def at(self, where: str, after: str = "") -> "InputError":
        """This error where it was read (``where: message``, a prompt file's line), its keywords
        kept as that file wrote them and as the error's fields."""
        located = InputError(f"{where}: {self}{after}", self.keyword, value=self.value, expected=self.expected)
        located.hints = self.hints
        return located

    def worded(self, name: Namer) -> str:
        """The message with its keywords as ``name`` words them (vdm_mitsuba.wording)."""
        return self.words.worded(name)

    def fields(self) -> dict:
        """The error as JSON (a status file's reason, the add-on's error file): the message in the
        API's words, keyword, value (its text when JSON has no such value), expected, hints and
        the words' parts."""
        value = self.value if isinstance(self.value, (str, int, float, bool, type(None))) else str(self.value)
        return {"message": str(self), "keyword": self.keyword, "value": value, "expected": self.expected,
                "hints": [{"keyword": hint.keyword, "text": hint.text} for hint in self.hints],
                "words": self.words.fields()}


class WriteFailed(InputError):
    """A file could not be written (a full disk, a missing permission): one line naming the file and
    the OS's reason, as a bad input is, but the command exits 1 (nothing was wrong with the input)."""

    @classmethod
    def of(cls, path, reason: str) -> "WriteFailed":
        return cls(f"{path}: could not be written ({reason})", value=str(path))


class NonFiniteGradients(InputError):
    """Most recent iterations had NaN or Inf gradients (usually fp16/bf16 overflow): the run stops."""


class Interrupted(Exception):
    """The run stopped early on request (Ctrl-C, SIGTERM, a stop file, or its callback); its
    checkpoint is saved when it had one. ``brush`` is the brush as it stood (a vdm_mitsuba.Brush)."""

    def __init__(self, iteration: int, checkpoint: Path | None, brush=None):
        kept = f"checkpoint saved to {checkpoint}" if checkpoint is not None else "no checkpoint kept"
        super().__init__(f"stopped at iteration {iteration}; {kept}")
        self.iteration, self.checkpoint, self.brush = iteration, checkpoint, brush


def flag_names(parser) -> Namer:
    """A command line's names, read from ``parser``'s own actions (argparse knows which flag
    sets which keyword, its dest): ``render_res = 8`` -> ``--render-res 8``, ``resume`` ->
    ``--resume``, a hint ``device='cpu'`` -> ``--device cpu``, ``half=True`` -> ``--half``,
    ``fade_width=0`` -> ``--no-fade`` (the switch whose constant it is). A keyword the parser
    has no flag for (a positional argument, or none) keeps its API words."""
    import shlex

    actions = {}
    for action in parser._actions:
        if action.option_strings:
            actions.setdefault(action.dest, []).append(action)

    def flag(action) -> str:
        return next((s for s in action.option_strings if s.startswith("--")), action.option_strings[0])

    def name(part: Named) -> str | None:
        found = actions.get(part.keyword, [])
        takes = [action for action in found if action.nargs != 0]
        if part.form == HINT:
            for action in found:
                same_kind = isinstance(action.const, bool) == isinstance(part.value, bool)
                if action.nargs == 0 and part.value is not ABSENT and same_kind and action.const == part.value:
                    return flag(action)
            if not takes:
                return None
            return f"{flag(takes[0])} {shlex.quote(part.value) if isinstance(part.value, str) else part.text}"
        if not found:
            return None
        return flag(found[0]) if part.form == BARE else f"{flag((takes or found)[0])} {part.text}"
    return name


# The names notes are said in (``say``): the door's, for the work it runs (``exit_status``).
_NAMES: contextvars.ContextVar = contextvars.ContextVar("names", default=None)


def spoken(line: str) -> str:
    """``line`` (a str, or Words) in the words of the door the work came through (``speaking``)."""
    name = _NAMES.get()
    return line.worded(name) if name is not None and isinstance(line, Words) else str(line)


def say(line: str) -> None:
    """Prints a note for the caller (on stderr) in the words of the door it came through."""
    print(spoken(line), file=sys.stderr, flush=True)


@contextlib.contextmanager
def speaking(name: Namer | None):
    """Notes said in the block (``say``) name keywords as ``name`` does."""
    token = _NAMES.set(name)
    try:
        yield
    finally:
        _NAMES.reset(token)


def exit_status(name: str, work: Callable[[], int], to_continue: str, after_ctrl_c: str, parser=None,
                refused: Callable[[InputError], object] | None = None) -> int:
    """Runs ``work`` and returns its status; a bad input (2), a write that failed (1) or a stop
    (130) is reported on stderr as one line starting with ``name``. ``to_continue`` says how to go on after a saved
    stop, ``after_ctrl_c`` what is left after an immediate one; ``parser`` (argparse) names the flags
    in errors and notes (``flag_names``); ``refused`` is also given a bad input (the CLI writes its
    fields for --error-json)."""
    names = None if parser is None else flag_names(parser)
    try:
        with speaking(names):
            return work()
    except InputError as err:
        print(f"{name}: error: {err if names is None else err.worded(names)}", file=sys.stderr)
        if refused is not None:
            refused(err)
        return 1 if isinstance(err, WriteFailed) else 2
    except Interrupted as stop:
        print(f"{name}: {stop}; {to_continue}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"{name}: interrupted; {after_ctrl_c}", file=sys.stderr)
        return 130
