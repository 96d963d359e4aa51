"""``vdm-mitsuba batch PROMPTS.txt --out DIR [--ray ADDRESS] [--library NAME.blend]``: one brush per
prompt line (vdm_mitsuba.jobs.batch), with ``generate``'s settings for all of them."""
from pathlib import Path

from ..progress import BrushBars
from .run import add_run_settings, run_settings


def add_batch_command(commands) -> None:
    parser = commands.add_parser(
        "batch", help="make one brush per line of a prompt file, here or on a Ray cluster (resumable)",
        description="One brush per prompt line under DIR (EXR, TOML, preview PNG) and a results table; a rerun "
                    "keeps finished brushes and continues interrupted ones. A line may end in '| keyword=value ...' "
                    "overrides for that prompt (init=, mask=, mask_ratio=, iterations=, ...; docs/batch.md).")
    parser.add_argument("prompts", type=Path, metavar="PROMPTS.txt", help="one prompt a line")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="folder for the brushes and results.json / results.md (made if missing)")
    parser.add_argument("--ray", metavar="ADDRESS", help="run one task per brush on the Ray cluster at HOST:PORT "
                        "(its head's port), or 'auto' to start a Ray on this machine")
    parser.add_argument("--library", type=Path, metavar="NAME.blend",
                        help="finally write the brushes as a Blender asset library (needs .venv-blender)")
    add_run_settings(parser, "generate")


def run_batch_command(args) -> int:
    from ..jobs.batch import run_batch
    from ..jobs.prompt_file import read_prompts

    entries = read_prompts(args.prompts)
    bars = BrushBars(not args.quiet)

    def report(line: str) -> None:
        bars.close()
        print(line, flush=True)

    try:
        run_batch(entries, args.out, ray=args.ray, library=args.library, callback=bars, report=report,
                  **run_settings(args, "generate"))
    finally:
        bars.close()
    print(f"wrote {len(entries)} brush{'es' * (len(entries) > 1)} and {args.out / 'results.md'}")
    return 0


BATCH_COMMANDS = {"batch": run_batch_command}
