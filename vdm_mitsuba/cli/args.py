"""What every command shares: argparse types from the run options, and the one table that turns
the API keyword an error names into the flag the user typed."""
import argparse
import re

from ..config import RunOption, run_options
from ..errors import InputError

# API keywords that are flags of the same name but not run options (vdm_mitsuba.api, .batch, .brush, .export,
# .blender, .evaluate, .extension).
OTHER_FLAGS = ("out", "half", "snapshot_every", "resume", "config", "ray", "library", "columns", "size", "frames",
               "radius", "view", "at", "prompt", "axes", "in_axes", "fade_width", "catalog", "clip", "executable")
FLAGS = {**{keyword: "--" + keyword.replace("_", "-") for keyword in OTHER_FLAGS},
         **{option.keyword: option.flag for command in ("generate", "fit") for option in run_options(command)}}
# Keyword values that a flag of another name gives (``fade_width=0`` is ``export --no-fade``).
VALUE_FLAGS = {"fade_width=0": "--no-fade", "clip=None": "--no-clip"}
# A hint in a message, a keyword as a Python call gives it (``use device='cpu'``, ``drop half=True``),
# or a quoted text (a prompt, a prompt file's overrides), which is the user's and stays as it is.
HINT = re.compile(r"""(?<!\w)(?:'[^']*'|"[^"]*")|(?<![\w-])([a-z][a-z_]*)=('[^'\s]*'|[^\s,;()'"]+)""")


# Keywords that are positional arguments of a command, named there as they are (`generate PROMPT`).
POSITIONAL = {"generate": ("prompt",), "prompt-weights": ("prompt",)}


def flag_message(err: InputError, command: str = "") -> str:
    """``err`` worded for ``command``'s command line: ``render_res = 8: expected ...`` ->
    ``--render-res 8: expected ...``, ``library: ...`` -> ``--library: ...`` (a positional
    argument's keyword stays as it is), and each hint as its flag is typed: ``use device='cpu'``
    -> ``use --device cpu``, ``drop half=True`` -> ``drop --half``."""
    message, keyword = str(err), err.keyword
    for joint, flag_joint in ((" = ", " "), (": ", ": "), (" ", " ")):
        if keyword in FLAGS and keyword not in POSITIONAL.get(command, ()) and message.startswith(keyword + joint):
            message = FLAGS[keyword] + flag_joint + message[len(keyword + joint):]
            break
    return flag_hints(message)


def flag_hints(text: str) -> str:
    """``text`` (a message, a run's note) with each hint ``keyword=value`` as its flag is typed."""
    return HINT.sub(_typed, text)


def _typed(hint: re.Match) -> str:
    """A hint ``keyword=value`` as its flag is typed; anything else stays as it is."""
    keyword, value = hint.groups()
    if hint[0] in VALUE_FLAGS:
        return VALUE_FLAGS[hint[0]]
    if keyword not in FLAGS:  # no flag, or a quoted text
        return hint[0]
    if value in ("True", "False"):  # a switch: its flag gives the value (--half, --no-template)
        return FLAGS[keyword]
    return FLAGS[keyword] + " " + value.strip("'")


def option_type(option: RunOption):
    """argparse type for ``option``: its own parsing (RunOption.parse), a one-line error otherwise."""
    def parse(text: str):
        try:
            return option.parse(text)
        except InputError as err:
            raise argparse.ArgumentTypeError(f"expected {str(err).rpartition(': expected ')[2]}, got {text!r}") \
                from None
    parse.__name__ = option.keyword
    return parse


def integer(text: str) -> int:
    """argparse type for counts: a one-line error for non-integers (ranges are checked by the command)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def number(text: str) -> float:
    """argparse type for real numbers: a one-line error for what is not one."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def made_folder(folder) -> str:
    """What the line naming an output adds when writing it made ``folder`` (vdm_mitsuba.files.new_folder,
    asked before the command ran), so a mistyped folder is seen: '' when there was none to make."""
    return "" if folder is None else f" (made the folder {folder})"
