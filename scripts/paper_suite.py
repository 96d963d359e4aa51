"""The paper's evaluation suite: its 40 prompts to brushes in one batch, with resume, a table and a contact sheet.

    python scripts/paper_suite.py --out out/suite [--prompts FILE] [--model M] [--iterations N]
                                  [--resolution R] [--render-res P] [--clip MODEL] ...

Prompts (default scenes/suite/prompts.txt, the paper's supplementary table): one a line; a line
ending in " (a)" .. " (f)" is a geometric structure on that base mesh, any other a surface detail.
  surface details      zero initial VDM and no mask, as the paper's comparison runs them
  geometric structures the category's initial shape and region mask from scenes/suite/
                       (scripts/make_suite_scenes.py; d is the built-in spike), mask held
                       for the whole run (mask_ratio 1, the paper's setting)
The diffusion model is loaded once and every brush runs in this process. Per prompt, OUT gets
brushes/NN_name.exr, its .toml and a .png of 12 shaded views; as each brush finishes its row
(mesh self-intersection, flipped faces, displacement range, border, and the geometry CLIP
score with --clip) is added to OUT/results.json and OUT/results.md; at the end OUT/contact_sheet.png
shows every brush. Rerunning the same command skips finished brushes (EXR and TOML present),
continues an interrupted one from its checkpoint and completes the table. Ctrl-C or SIGTERM
stop after the current iteration, saving its checkpoint.
"""
import argparse
import json
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vdm_mitsuba.config import (DEFAULT_MODEL, GUIDANCE_NAMES, GridConfig, GuidanceConfig, OptimConfig,
                                RenderConfig, RunConfig)
from vdm_mitsuba.errors import InputError, exit_status

REPO = Path(__file__).resolve().parent.parent
SUITE = REPO / "scenes" / "suite"
PROMPTS = SUITE / "prompts.txt"
_CATEGORY = re.compile(r"(?P<prompt>.*\S)\s+\((?P<category>[a-f])\)")
SURFACE = "surface"


@dataclass(frozen=True)
class Entry:
    """One prompt of the suite: its place (1-based), text and base mesh ('surface' or a-f)."""

    index: int
    prompt: str
    category: str

    @property
    def name(self) -> str:
        """File stem: the index and the prompt's words, e.g. '32_a_horn_of_a_dragon'."""
        words = re.sub(r"[^a-z0-9]+", "_", self.prompt.lower()).strip("_")[:60].rstrip("_")
        return f"{self.index:02d}_{words}"


def read_prompts(path) -> list[Entry]:
    """The entries of a prompt list; an empty file, an empty line or a repeated prompt is an InputError."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"--prompts {path}: expected a readable UTF-8 text file, one prompt a line ({err})") from None
    if not lines:
        raise InputError(f"--prompts {path}: expected one prompt a line, the file is empty")
    entries, seen = [], {}
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if not text:
            raise InputError(f"--prompts {path}: line {number} is empty; expected one prompt on every line")
        match = _CATEGORY.fullmatch(text)
        prompt, category = (match["prompt"], match["category"]) if match else (text, SURFACE)
        key = " ".join(prompt.lower().split())
        if key in seen:
            raise InputError(f"--prompts {path}: line {number} repeats line {seen[key]} ({prompt!r})")
        seen[key] = number
        entries.append(Entry(len(entries) + 1, prompt, category))
    return entries


def grid_config(entry: Entry, resolution: int) -> GridConfig:
    """Zero start without a mask for surface details; the category's shape and mask otherwise."""
    if entry.category == SURFACE:
        return GridConfig(resolution=resolution)
    init = "spike" if entry.category == "d" else str(SUITE / f"{entry.category}_init.exr")
    return GridConfig(resolution=resolution, init=init, mask=str(SUITE / f"{entry.category}_mask.png"), mask_ratio=1.0)


def run_config(entry: Entry, args) -> RunConfig:
    return RunConfig(grid=grid_config(entry, args.resolution),
                     render=RenderConfig(resolution=args.render_res, views=args.views, device=args.device),
                     optim=OptimConfig(iterations=args.iterations, lam=args.lam, laplacian_reg=args.laplacian_reg,
                                       seed=args.seed),
                     guidance=GuidanceConfig(prompt=entry.prompt, name=args.guidance, model=args.model,
                                             cfg_scale=args.cfg_scale))


def is_finished(exr: Path) -> bool:
    return exr.is_file() and exr.with_suffix(".toml").is_file()


class Results:
    """OUT/results.json and OUT/results.md: one row per finished brush, rewritten atomically on each add."""

    def __init__(self, out: Path, entries: list[Entry], settings: dict):
        self.json, self.md = out / "results.json", out / "results.md"
        self.order = {e.name: e.index for e in entries}
        self.settings = settings
        self.rows = {}
        if self.json.is_file():
            try:
                saved = json.loads(self.json.read_text())
                self.rows = {row["name"]: row for row in saved["rows"] if row["name"] in self.order}
            except (ValueError, KeyError, TypeError) as err:
                raise InputError(f"{self.json}: expected this suite's results table ({err}); "
                                 "move it away to rebuild it from the brushes") from None

    def add(self, row: dict) -> None:
        from vdm_mitsuba.evaluate import markdown_table
        from vdm_mitsuba.files import atomic_path

        self.rows[row["name"]] = row
        rows = sorted(self.rows.values(), key=lambda r: self.order[r["name"]])
        with atomic_path(self.json) as tmp:
            tmp.write_text(json.dumps({"settings": self.settings, "rows": rows}, indent=2) + "\n")
        settings = ", ".join(f"{k} {v}" for k, v in self.settings.items())
        table = markdown_table(rows, "name", (("base", "category"), ("seconds", "seconds")))
        with atomic_path(self.md) as tmp:
            tmp.write_text(f"# Paper suite: {len(rows)} of {len(self.order)} brushes\n\n{settings}\n\n{table}")


def label(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (H, W, 3) in [0, 1] with ``text`` written in its top-left corner."""
    from PIL import Image, ImageDraw

    pil = Image.fromarray((np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8))
    ImageDraw.Draw(pil).text((3, 2), text, fill=(0, 0, 0))
    return np.asarray(pil, np.float32) / 255


def finish_row(entry: Entry, exr: Path, args, clip, seconds) -> tuple[dict, np.ndarray]:
    """The results row of a written brush and its tile for the contact sheet; writes its preview PNG."""
    from vdm_mitsuba.evaluate import VIEWS, clip_figures, geometry_figures, shaded_renders
    from vdm_mitsuba.files import read_exr, write_png
    from vdm_mitsuba.preview import contact_sheet

    vdm = read_exr(exr)
    renders = shaded_renders(vdm, VIEWS, args.view_size)
    write_png(exr.with_suffix(".png"), contact_sheet(renders, 4))
    row = {"name": entry.name, "index": entry.index, "category": entry.category, "seconds": seconds,
           **geometry_figures(vdm), **clip_figures(renders, entry.prompt, clip, "no --clip")}
    return row, renders[1]  # 30 degrees round from the -Y side: brush +X to the right


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "out" / "paper_suite", help="output folder (made if missing)")
    parser.add_argument("--prompts", type=Path, default=PROMPTS, help="prompt list, one a line (default: the paper's 40)")
    parser.add_argument("--model", default=DEFAULT_MODEL, help=f"diffusion model, hub id or folder (default {DEFAULT_MODEL})")
    parser.add_argument("--guidance", choices=GUIDANCE_NAMES, default="se-sds", help="se-sds (the paper's), sds or csd")
    parser.add_argument("--cfg-scale", type=float, default=100.0)
    parser.add_argument("--iterations", type=int, default=10000)
    parser.add_argument("--resolution", type=int, default=512, help="VDM pixels per side")
    parser.add_argument("--render-res", type=int, default=512, help="normal-map pixels per side")
    parser.add_argument("--views", type=int, default=4, help="cameras per iteration")
    parser.add_argument("--lambda", dest="lam", type=float, default=15.0, help="Sobolev lambda (0: no preconditioning)")
    parser.add_argument("--laplacian-reg", type=float, default=0.0, help="Laplacian regularisation weight (baseline)")
    parser.add_argument("--seed", type=int, default=201)
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    parser.add_argument("--clip", help="score each brush with this CLIP (hub id or folder); default: no CLIP score")
    parser.add_argument("--view-size", type=int, default=224, help="pixels of the 12 shaded views (CLIP, previews)")
    parser.add_argument("--snapshot-every", type=int, default=0, help="checkpoint (and snapshot) every K iterations")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser.parse_args(argv)


def run(args) -> int:
    from vdm_mitsuba.backend import check_device
    from vdm_mitsuba.files import write_png
    from vdm_mitsuba.preview import contact_sheet

    check_device(args.device)  # CLIP and the model both run there
    if args.view_size < 16:
        raise InputError(f"--view-size {args.view_size}: expected at least 16 pixels")
    entries = read_prompts(args.prompts)
    configs = [run_config(e, args) for e in entries]  # bad settings fail before anything is loaded
    exrs = [args.out / "brushes" / f"{e.name}.exr" for e in entries]
    settings = {"model": args.model, "guidance": args.guidance, "iterations": args.iterations,
                "resolution": args.resolution, "render_res": args.render_res, "views": args.views, "lambda": args.lam,
                "laplacian_reg": args.laplacian_reg, "seed": args.seed, "clip": args.clip}
    results = Results(args.out, entries, settings)
    pending = [k for k, exr in enumerate(exrs) if not is_finished(exr)]
    guidance = {}
    if pending:
        from vdm_mitsuba.guidance import load_components, make_guidance, model_dtype

        components = load_components(args.model, args.device, model_dtype(configs[pending[0]].guidance.precision))
        for k in pending:  # every prompt is checked (and embedded) before the first brush runs
            g = configs[k].guidance
            try:
                guidance[k] = make_guidance(g.name, components, g.prompt, g.cfg_scale, g.use_template,
                                            g.negative_prompt)
            except InputError as err:  # lines are entries one to one: empty lines are refused
                raise InputError(f"--prompts {args.prompts} line {entries[k].index}: {err}") from None
    clip = None
    if args.clip:
        from vdm_mitsuba.clip import load_clip
        from vdm_mitsuba.evaluate import clip_text

        clip = load_clip(args.clip, args.device)
        for entry in entries:
            clip.check_text(clip_text(entry.prompt))

    (args.out / "brushes").mkdir(parents=True, exist_ok=True)  # only once the model and prompts are good
    tiles = []
    for k, (entry, config, exr) in enumerate(zip(entries, configs, exrs)):
        if k in guidance:
            seconds = run_brush(entry, len(entries), config, guidance[k], exr, args)
        elif (entry.name in results.rows and exr.with_suffix(".png").is_file()
              and (clip is None or results.rows[entry.name].get("clip_model") == clip.name)):
            print(f"[{entry.index}/{len(entries)}] kept {exr.name}{settings_note(exr, config)}", flush=True)
            tiles.append(label(preview_tile(exr.with_suffix(".png")), str(entry.index)))
            continue
        else:  # finished before its row (or preview, or the CLIP score asked for now): measured, not redone
            print(f"[{entry.index}/{len(entries)}] kept {exr.name}{settings_note(exr, config)}; measuring it",
                  flush=True)
            seconds = results.rows.get(entry.name, {}).get("seconds")
        row, tile = finish_row(entry, exr, args, clip, seconds)
        results.add(row)
        tiles.append(label(tile, str(entry.index)))
        clip_score = f", geometry CLIP {row['clip_score']:.4f}" if row["clip_score"] is not None else ""
        print(f"  {exr.name}: self-intersection {100 * row['self_intersection']:.2f} %{clip_score}"
              f"{f', {seconds:.0f} s' if seconds is not None else ''}", flush=True)
    write_png(args.out / "contact_sheet.png", contact_sheet(np.stack(tiles), min(8, len(tiles))))
    print(f"wrote {results.md}, {results.json} and {args.out / 'contact_sheet.png'}")
    return 0


def run_brush(entry: Entry, count: int, config: RunConfig, guidance, exr: Path, args) -> float:
    """Runs one brush to EXR + TOML (continuing from its checkpoint if there is one); returns seconds."""
    from vdm_mitsuba.cli.run import ProgressBar
    from vdm_mitsuba.jobs import Outputs, run_job

    resume = Outputs(exr).checkpoint.is_file()
    print(f"[{entry.index}/{count}] {entry.prompt} ({entry.category}){', resuming' if resume else ''}", flush=True)
    start = time.perf_counter()
    try:
        run_job(config, guidance, Outputs(exr, snapshot_every=args.snapshot_every, resume=resume),
                ProgressBar(not args.quiet))
    except InputError as err:
        if resume:  # a checkpoint left by a run with other settings
            raise InputError(f"{exr.name}: {err}; delete it to start this brush afresh") from None
        raise
    return round(time.perf_counter() - start, 1)


def settings_note(exr: Path, config: RunConfig) -> str:
    """'' when the finished brush was made with ``config``, else a note naming what differs."""
    try:
        saved = RunConfig.load(exr.with_suffix(".toml"))
    except InputError:
        return " (its TOML is not a readable run config)"
    diffs = [name for name, _, _ in config.differences(saved)]
    return f" (made with other settings: {', '.join(diffs)})" if diffs else ""


def preview_tile(png: Path) -> np.ndarray:
    """The contact-sheet view (the second of 12, 4 to a row) cut from a brush's preview PNG."""
    from vdm_mitsuba.files import read_png

    sheet = read_png(png)
    size = sheet.shape[1] // 4
    return sheet[:size, size:2 * size, :3]


def main(argv=None) -> int:
    args = parse_args(argv)
    return exit_status("paper_suite.py", lambda: run(args),
                       "rerun the same command to continue (finished brushes are kept)",
                       "finished brushes and their rows are kept")


if __name__ == "__main__":
    sys.exit(main())
