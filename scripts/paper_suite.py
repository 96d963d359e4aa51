"""The paper's evaluation suite: its 40 prompts made by ``batch``, scored with ``eval``'s figures, a table, a sheet.

    python scripts/paper_suite.py --out out/suite [--prompts FILE] [--model M] [--iterations N]
                                  [--resolution R] [--render-res P] [--clip MODEL] [--ray ADDRESS] ...

Prompts (default scenes/suite/prompts.txt, the paper's supplementary table): one a line; a line
ending in " (a)" .. " (f)" is a geometric structure on that base mesh, any other a surface detail.
  surface details      zero initial VDM and no mask, as the paper's comparison runs them
  geometric structures the category's initial shape and region mask from scenes/suite/
                       (scripts/make_suite_scenes.py; d is the built-in spike), mask held
                       for the whole run (mask_ratio 1, the paper's setting)
Each line becomes a batch entry with those as its overrides (vdm_mitsuba.jobs.batch), named
NN_prompt_words, and the batch makes the brushes in OUT/brushes (EXR, TOML, preview PNG and the
batch's own table): here one after another with the model loaded once, or with --ray on a Ray
cluster. Rerunning the same command keeps finished brushes and continues an interrupted one
from its checkpoint. Then every brush is scored (mesh self-intersection, flipped faces,
displacement range, border, and the geometry CLIP score with --clip) into OUT/results.json and
OUT/results.md with its base mesh, and OUT/contact_sheet.png shows every brush.
"""
import argparse
import re
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from vdm_mitsuba.config import run_options
from vdm_mitsuba.errors import InputError, exit_status
from vdm_mitsuba.jobs.batch import entry_configs, run_batch
from vdm_mitsuba.jobs.prompt_file import parse_prompts, read_lines
from vdm_mitsuba.progress import quiet_libraries
from vdm_mitsuba.wording import Words, named

REPO = Path(__file__).resolve().parent.parent
SUITE = REPO / "scenes" / "suite"
PROMPTS = SUITE / "prompts.txt"
_CATEGORY = re.compile(r"(?P<prompt>.*\S)\s+\((?P<category>[a-f])\)")
SURFACE = "surface"
# The run options the suite takes, as generate's (the paper's comparisons vary these).
SUITE_OPTIONS = ("model", "guidance", "cfg_scale", "iterations", "resolution", "render_res", "views", "lam",
                 "laplacian_reg", "seed", "device")


def category_overrides(category: str) -> str:
    """A prompt line's overrides for base mesh ``category``: none for surface details; the category's
    initial shape and mask, held all the way, for geometric structures."""
    if category == SURFACE:
        return ""
    init = "spike" if category == "d" else str(SUITE / f"{category}_init.exr")
    return f" | init={shlex.quote(init)} mask={shlex.quote(str(SUITE / f'{category}_mask.png'))} mask_ratio=1"


def read_prompts(path) -> tuple[list, list[str]]:
    """The batch entries of a suite prompt list (named NN_prompt_words) and each one's base mesh
    ('surface' or a-f); empty, repeated or unreadable lines are InputErrors, as for ``batch``."""
    lines, categories = [], []
    for line in read_lines(path):
        match = _CATEGORY.fullmatch(line.strip())
        prompt, category = (match["prompt"], match["category"]) if match else (line, SURFACE)
        lines.append(prompt + category_overrides(category))
        categories.append(category)
    entries = parse_prompts(lines, Path(path))
    return [replace(e, name=f"{k:02d}_{e.name}") for k, e in enumerate(entries, 1)], categories


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "out" / "paper_suite",
                        help="output folder (made if missing)")
    parser.add_argument("--prompts", type=Path, default=PROMPTS,
                        help="prompt list, one a line (default: the paper's 40)")
    for option in run_options("generate"):  # generate's own flags, defaults and checks
        if option.keyword in SUITE_OPTIONS:
            parser.add_argument(option.flag, dest=option.keyword, type=option.parse, choices=option.choices,
                                default=option.default, help=f"{option.help} (default {option.default})")
    parser.add_argument("--ray", metavar="ADDRESS", help="make the brushes on the Ray cluster at HOST:PORT, or 'auto'")
    parser.add_argument("--clip", help="score each brush with this CLIP (hub id or folder); default: no CLIP score")
    parser.add_argument("--view-size", type=int, default=224, help="pixels of the 12 shaded views CLIP scores")
    parser.add_argument("--snapshot-every", type=int, default=0, help="checkpoint (and snapshot) every K iterations")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def run(args) -> int:
    from vdm_mitsuba.backend import check_device
    from vdm_mitsuba.evaluation import clip_text, markdown_table, write_report
    from vdm_mitsuba.exchange.images import write_png
    from vdm_mitsuba.preview import contact_sheet
    from vdm_mitsuba.progress import BrushBars

    if args.view_size < 16:
        raise InputError(Words(named("view_size", args.view_size), ": expected at least 16 pixels"))
    entries, categories = read_prompts(args.prompts)
    options = {keyword: getattr(args, keyword) for keyword in SUITE_OPTIONS}
    entry_configs(entries, **options)  # bad settings fail before the output folder is made
    check_device(args.device)  # CLIP and the model both run there
    clip = None
    if args.clip:  # a CLIP that cannot score fails before any brush is made
        from vdm_mitsuba.clip import load_clip

        clip = load_clip(args.clip, args.device)
        for entry in entries:
            clip.check_text(clip_text(entry.prompt))

    args.out.mkdir(parents=True, exist_ok=True)
    bars = BrushBars(not args.quiet)

    def report(line: str) -> None:
        bars.close()
        print(line, flush=True)

    try:
        made = run_batch(entries, args.out / "brushes", ray=args.ray, snapshot_every=args.snapshot_every,
                         callback=bars, report=report, **options)
    finally:
        bars.close()
    rows, tiles = [], []
    for k, (entry, category, row) in enumerate(zip(entries, categories, made, strict=True), 1):
        exr = args.out / "brushes" / f"{entry.name}.exr"
        rows.append({**row, "name": entry.name, "index": k, "category": category,
                     **score(exr, entry.prompt, clip, args.view_size)})
        tiles.append(label(preview_tile(exr.with_suffix(".png")), str(k)))
    settings = {**options, "clip": args.clip}
    table = markdown_table(rows, "name", (("base", "category"), ("seconds", "seconds")))
    json_path, md_path = write_report(args.out / "results", {"settings": settings, "rows": rows},
                                      f"# Paper suite: {len(rows)} of {len(entries)} brushes\n\n"
                                      f"{', '.join(f'{k} {v}' for k, v in settings.items())}\n\n{table}")
    write_png(args.out / "contact_sheet.png", contact_sheet(np.stack(tiles), min(8, len(tiles))))
    print(f"wrote {md_path}, {json_path} and {args.out / 'contact_sheet.png'}")
    return 0


def score(exr: Path, prompt: str, clip, size: int) -> dict:
    """``eval``'s CLIP figures of brush ``exr`` (12 shaded views of ``size`` pixels), or why there are none."""
    from vdm_mitsuba.evaluation import VIEWS, clip_figures
    from vdm_mitsuba.exchange.images import read_exr
    from vdm_mitsuba.preview import shaded_renders

    renders = shaded_renders(read_exr(exr), VIEWS, size) if clip is not None else None
    return clip_figures(renders, prompt, clip, "no --clip")


def label(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (H, W, 3) in [0, 1] with ``text`` written in its top-left corner."""
    from PIL import Image, ImageDraw

    pil = Image.fromarray((np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8))
    ImageDraw.Draw(pil).text((3, 2), text, fill=(0, 0, 0))
    return np.asarray(pil, np.float32) / 255


def preview_tile(png: Path) -> np.ndarray:
    """The contact-sheet view (the second of 12, 4 to a row: 30 degrees round from the -Y side,
    brush +X to the right) cut from a brush's preview PNG."""
    from vdm_mitsuba.exchange.images import read_png

    sheet = read_png(png)
    size = sheet.shape[1] // 4
    return sheet[:size, size:2 * size, :3]


def main(argv=None) -> int:
    quiet_libraries()
    parser = build_parser()
    args = parser.parse_args(argv)
    return exit_status("paper_suite.py", lambda: run(args),
                       "rerun the same command to continue (finished brushes are kept)",
                       "finished brushes and their rows are kept", parser)  # errors name its flags


if __name__ == "__main__":
    sys.exit(main())
