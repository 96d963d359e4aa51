"""What every command shares: argparse types from the run options, counts and numbers."""
import argparse

from ..config import RunOption, run_options
from ..errors import InputError


def option_type(option: RunOption):
    """argparse type for ``option``: its own parsing (RunOption.parse), a one-line error otherwise."""
    def parse(text: str):
        try:
            return option.parse(text)
        except InputError as err:
            raise argparse.ArgumentTypeError(f"expected {err.expected}, got {text!r}") from None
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


def given_options(args, command: str) -> dict:
    """The run options of ``command`` that the command line gave (their flags default to absent), by keyword."""
    keywords = {option.keyword for option in run_options(command)}
    return {key: value for key, value in vars(args).items() if key in keywords}


def made_folder(folder) -> str:
    """What the line naming an output adds when writing it made ``folder`` (vdm_mitsuba.exchange.atomic.new_folder,
    asked before the command ran), so a mistyped folder is seen: '' when there was none to make."""
    return "" if folder is None else f" (made the folder {folder})"
