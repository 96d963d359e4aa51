"""Argument types shared by every command: one-line errors for values argparse cannot read."""
import argparse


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


TYPES = {int: integer, float: number, str: str}  # by a run option's field type
