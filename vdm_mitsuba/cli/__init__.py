"""The ``vdm-mitsuba`` command line: one client of the Python API (vdm_mitsuba.api, .brush).

Run settings come, lowest first, from the dataclass defaults, the command's own defaults, a
``--config`` TOML file (the same fields as the OUT.toml a run writes) and the flags given.
"""
import argparse
import sys
from pathlib import Path

from ..errors import exit_status
from ..extras import check_extras
from ..progress import quiet_libraries
from .batch import BATCH_COMMANDS, add_batch_command
from .brush import BRUSH_COMMANDS, add_brush_commands
from .doctor import DOCTOR_COMMANDS, add_doctor_command
from .evaluate import EVAL_COMMANDS, add_eval_command
from .extension import EXTENSION_COMMANDS, add_extension_commands
from .harvest import HARVEST_COMMANDS, add_harvest_command
from .pick import PICK_COMMANDS, add_pick_command
from .run import RUN_COMMANDS, add_run_commands
from .studio import STUDIO_COMMANDS, add_studio_command

# Each family of commands: what adds its subparsers, and its run functions by command name (one line each).
REGISTRY = (
    (add_run_commands, RUN_COMMANDS),
    (add_pick_command, PICK_COMMANDS),
    (add_harvest_command, HARVEST_COMMANDS),
    (add_batch_command, BATCH_COMMANDS),
    (add_brush_commands, BRUSH_COMMANDS),
    (add_eval_command, EVAL_COMMANDS),
    (add_studio_command, STUDIO_COMMANDS),
    (add_doctor_command, DOCTOR_COMMANDS),
    (add_extension_commands, EXTENSION_COMMANDS),
)
COMMANDS = {name: run for _, commands in REGISTRY for name, run in commands.items()}
# The extras (vdm_mitsuba.extras) a command needs, from its arguments; the others need only the core.
NEEDS = {
    "generate": lambda args: ["text"],
    "batch": lambda args: ["text"] + (["ray"] if args.ray else []),
    "prompt-weights": lambda args: ["text"],
    "studio": lambda args: ["studio"],
    "eval": lambda args: ["text"] if args.clip else [],  # CLIP; --no-clip needs none
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vdm-mitsuba", description="Vector displacement map (VDM) sculpting brushes.")
    parser.add_argument("--error-json", type=Path, metavar="FILE",
                        help="on bad input, also write the error's fields to FILE as JSON (keyword, value, "
                             "expected, hints, words), for a program that runs this command to word it")
    commands = parser.add_subparsers(dest="command", required=True)
    for add_commands, _ in REGISTRY:
        add_commands(commands)
    return parser


def command_parsers(parser: argparse.ArgumentParser) -> dict:
    """Each command's own parser, by name."""
    return next(action for action in parser._actions if isinstance(action, argparse._SubParsersAction)).choices


def main(argv=None) -> int:
    quiet_libraries()  # before any command imports the libraries
    parser = build_parser()
    args = parser.parse_args(argv)
    to_continue = ("rerun the same command to continue (finished brushes are kept)" if args.command == "batch"
                   else "rerun the same command with --resume to continue")
    return exit_status(f"vdm-mitsuba {args.command}", lambda: run(args), to_continue,
                       "no output was written", command_parsers(parser)[args.command],
                       None if args.error_json is None else lambda err: write_fields(args.error_json, err))


def run(args) -> int:
    """The command ``args`` names, once the extras it needs are found installed."""
    check_extras(args.command, NEEDS.get(args.command, lambda _: [])(args))
    return COMMANDS[args.command](args)


def write_fields(path: Path, err) -> None:
    """``err``'s fields as JSON at ``path`` (--error-json), atomically."""
    import json

    from ..exchange.atomic import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(err.fields()))


if __name__ == "__main__":
    sys.exit(main())
