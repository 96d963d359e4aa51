"""``vdm-mitsuba eval``: the paper's quality figures for brush EXRs, printed and saved as JSON + Markdown."""
from pathlib import Path

from ..errors import InputError
from ..evaluate import SIZE, VIEWS, brush_prompt, clip_text, evaluate_vdm, markdown_table, report_paths, write_report
from ..files import read_exr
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
    parser.add_argument("--no-clip", action="store_true", help="leave the CLIP score out (no model needed)")
    parser.add_argument("--views", type=integer, default=VIEWS, help=f"shaded views per brush for CLIP (default {VIEWS})")
    parser.add_argument("--size", type=integer, default=SIZE, help=f"pixels per view (default {SIZE})")
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu", help="where CLIP runs (default cpu)")
    parser.add_argument("--out", type=Path, default=Path("eval_report"),
                        help="writes REPORT.json and REPORT.md (default eval_report in this folder)")


def run_eval(args) -> int:
    report_paths(args.out)  # a bad output folder fails before any work
    for flag, value in (("--views", args.views), ("--size", args.size)):
        if value < 1:
            raise InputError(f"{flag} {value}: expected a positive count")
    prompts = args.prompt or []
    if len(prompts) not in (0, 1, len(args.brushes)):
        raise InputError(f"--prompt given {len(prompts)} times for {len(args.brushes)} brush(es): "
                         "expected once for all of them or once per brush")
    for prompt in prompts:
        if not prompt.strip():
            raise InputError(f"--prompt {prompt!r}: expected a non-empty text")
    vdms = [read_exr(path) for path in args.brushes]  # every brush is checked before any is scored
    named = [prompts[0] if len(prompts) == 1 else prompts[k] if prompts else brush_prompt(path)
             for k, path in enumerate(args.brushes)]
    clip = None
    if not args.no_clip and any(named):
        from ..backend import check_device
        from ..clip import load_clip

        check_device(args.device)
        clip = load_clip(args.clip, args.device)
        for prompt in filter(None, named):
            clip.check_text(clip_text(prompt))
    rows = []
    for path, vdm, prompt in zip(args.brushes, vdms, named, strict=True):
        rows.append({"brush": str(path), **evaluate_vdm(vdm, prompt, clip, args.views, args.size, "--no-clip")})
    markdown = markdown_table(rows)
    report = {"clip_model": clip.name if clip else None, "views": args.views, "size": args.size, "brushes": rows}
    json_path, md_path = write_report(args.out, report, markdown)
    print(markdown, end="")
    print(f"wrote {json_path} and {md_path}")
    return 0


EVAL_COMMANDS = {"eval": run_eval}
