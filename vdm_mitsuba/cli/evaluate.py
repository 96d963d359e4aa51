"""``vdm-mitsuba eval``: the paper's quality figures for brush EXRs, printed and saved as JSON + Markdown."""
from pathlib import Path

from ..backend import DEVICES
from ..evaluation import SIZE, VIEWS, evaluate, markdown_table, report_paths
from .args import integer


def add_eval_command(commands) -> None:
    """Adds the ``eval`` subparser to ``commands``."""
    from ..clip import DEFAULT_CLIP

    parser = commands.add_parser("eval", help="mesh quality and geometry CLIP score of brush EXRs (paper Table 1)",
                                 description="Self-intersection ratio, flipped faces, displacement range, border "
                                             "and the geometry CLIP score of each brush's grid mesh.")
    parser.add_argument("brushes", nargs="+", type=Path, metavar="BRUSH.exr", help="brush EXRs")
    parser.add_argument("--prompt", action="append", help="the text each brush is scored against: once for all, "
                        "or once per brush in order (default: BRUSH.toml's [guidance] prompt)")
    parser.add_argument("--clip", default=DEFAULT_CLIP, help=f"CLIP hub id or local folder (default {DEFAULT_CLIP})")
    parser.add_argument("--no-clip", dest="clip", action="store_const", const=None,
                        help="leave the CLIP score out (no model needed)")
    parser.add_argument("--views", type=integer, default=VIEWS,
                        help=f"shaded views per brush for CLIP (default {VIEWS})")
    parser.add_argument("--size", type=integer, default=SIZE, help=f"pixels per view (default {SIZE})")
    parser.add_argument("--device", choices=DEVICES, default="cpu", help="where CLIP runs (default cpu)")
    parser.add_argument("--out", type=Path, default=Path("eval_report"),
                        help="writes REPORT.json and REPORT.md (default eval_report in this folder)")


def run_eval(args) -> int:
    report = evaluate(args.brushes, args.prompt, args.clip, args.views, args.size,
                      args.device, args.out)
    print(markdown_table(report["brushes"]), end="")
    json_path, md_path = report_paths(args.out)
    print(f"wrote {json_path} and {md_path}")
    return 0


EVAL_COMMANDS = {"eval": run_eval}
