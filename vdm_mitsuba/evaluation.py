"""``vdm-mitsuba eval``: the paper's quality figures for brush EXRs, printed and saved as JSON + Markdown.

Per brush, on its grid mesh (one vertex per pixel, vdm_mitsuba.grid): the mesh self-intersection
ratio, flipped faces, the displacement range per axis, whether the border is exactly zero, and
the geometry CLIP score of the prompt against 12 shaded uniform-albedo views (vdm_mitsuba.preview)
when the brush has a prompt: --prompt, else BRUSH.toml's [guidance] prompt.
"""
import json
from pathlib import Path

import numpy as np

from .config import brush_prompt
from .errors import InputError
from .exchange.atomic import atomic_path, check_output_path
from .metrics import AXES, border_is_zero, clip_similarities, displacement_range, flipped_faces, self_intersecting_faces
from .preview import shaded_renders
from .wording import Words, bare

VIEWS = 12  # the paper scores 12 views
SIZE = 224  # pixels per view: CLIP ViT-B/32's input, so the processor does not rescale


def clip_text(prompt: str) -> str:
    """The prompt CLIP reads: Compel weighting syntax dropped ("A horn++ of a deer" -> "A horn of a deer")."""
    from .guidance import prompts

    if not prompts.has_weighting(prompt):
        return prompt
    try:
        prompts.check_syntax(prompt, "prompt")
    except InputError:  # not weighting syntax Compel reads as such: CLIP gets the text as written
        return prompt
    return " ".join(text for text, _ in prompts.weighted_fragments(prompt))


def geometry_figures(vdm: np.ndarray) -> dict:
    """Mesh figures of an (R, R, 3) VDM's grid mesh: ratios are fractions of all faces, ranges
    [min, max] per axis in brush radii."""
    from .grid import grid_faces, vdm_to_vertices

    vertices, faces = vdm_to_vertices(vdm), grid_faces(vdm.shape[0])
    crossing = self_intersecting_faces(vertices, faces)
    flipped = flipped_faces(vertices, faces)
    return {"resolution": int(vdm.shape[0]), "faces": len(faces),
            "self_intersecting_faces": int(crossing.sum()), "self_intersection": float(crossing.mean()),
            "flipped_faces": int(flipped.sum()), "flipped": float(flipped.mean()),
            "range": {axis: [float(lo), float(hi)]
                      for axis, (lo, hi) in zip(AXES, displacement_range(vdm), strict=True)},
            "border_zero": border_is_zero(vdm)}


def clip_figures(renders: np.ndarray, prompt: str | None, clip=None, note: str = "CLIP not run") -> dict:
    """The geometry CLIP score of ``renders`` (N, H, W, 3) against ``prompt``: the mean over views,
    and each view's; without a prompt or a CLIP, None and ``note`` saying why."""
    if prompt is None:
        return {"prompt": None, "clip_score": None, "clip_note": "no prompt"}
    if clip is None:
        return {"prompt": prompt, "clip_score": None, "clip_note": note}
    scores = clip_similarities(renders, clip_text(prompt), clip)
    return {"prompt": prompt, "clip_score": float(scores.mean()), "clip_views": [float(s) for s in scores],
            "clip_model": clip.name}


def evaluate_vdm(vdm: np.ndarray, prompt: str | None = None, clip=None, views: int = VIEWS,
                 size: int = SIZE, note: str = "CLIP not run") -> dict:
    """``geometry_figures`` and ``clip_figures`` of one (R, R, 3) VDM (renders made only when scored)."""
    renders = shaded_renders(vdm, views, size) if prompt is not None and clip is not None else None
    return {**geometry_figures(vdm), **clip_figures(renders, prompt, clip, note)}


def evaluate(brushes, prompts=None, clip: str | None = None, views: int = VIEWS, size: int = SIZE,
             device: str = "cpu", out=None) -> dict:
    """The ``eval`` report of brush EXRs: each brush's ``evaluate_vdm`` figures, scored with CLIP
    ``clip`` (a hub id or folder; None for no score) against its prompt.

    prompts: None (each brush's TOML prompt), one text for all, or one per brush.
    out    : REPORT to write as REPORT.json and REPORT.md (checked before any work), or None.
    Returns {"clip_model", "views", "size", "brushes": rows}; every brush is read and every
    prompt checked before any is scored.
    """
    from .exchange.images import read_exr
    from .preview import check_counts

    brushes = [Path(path) for path in brushes]
    if out is not None:
        report_paths(out)
    check_counts(views=views, size=size)
    prompts = [prompts] if isinstance(prompts, str) else list(prompts or [])
    if len(prompts) not in (0, 1, len(brushes)):
        raise InputError(Words(bare("prompt"), f": given {len(prompts)} times for {len(brushes)} brush(es): "
                               "expected once for all of them or once per brush"))
    for prompt in prompts:
        if not prompt.strip():
            raise InputError.bad_value("prompt", prompt, "a non-empty text")
    vdms = [read_exr(path) for path in brushes]
    named = [prompts[0] if len(prompts) == 1 else prompts[k] if prompts else brush_prompt(path)
             for k, path in enumerate(brushes)]
    loaded = None
    if clip is not None and any(named):
        from .backend import check_device
        from .clip import load_clip

        check_device(device)
        loaded = load_clip(clip, device)
        for prompt in filter(None, named):
            loaded.check_text(clip_text(prompt))
    rows = [{"brush": str(path), **evaluate_vdm(vdm, prompt, loaded, views, size, "no CLIP asked for")}
            for path, vdm, prompt in zip(brushes, vdms, named, strict=True)]
    report = {"clip_model": loaded.name if loaded else None, "views": views, "size": size, "brushes": rows}
    if out is not None:
        write_report(out, report, markdown_table(rows))
    return report


def _percent(fraction: float, count: int) -> str:
    return f"{100 * fraction:.2f} % ({count})"


def _range(lo_hi) -> str:
    return f"{lo_hi[0]:+.3f} .. {lo_hi[1]:+.3f}"


def markdown_table(rows: list[dict], name_key: str = "brush", extra: tuple = ()) -> str:
    """A Markdown table of ``evaluate_vdm`` rows (each with ``name_key``), a mean row last.

    ``extra``: (header, key) pairs of further columns taken as they are from the rows.
    """
    header = [name_key, *(h for h, _ in extra), "prompt", "self-intersection", "flipped", "x range", "y range",
              "z range", "border zero", "geometry CLIP"]
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        clip = f"{row['clip_score']:.4f}" if row["clip_score"] is not None else f"- ({row['clip_note']})"
        cells = [str(row[name_key]), *(str(row.get(key, "")) for _, key in extra), row["prompt"] or "-",
                 _percent(row["self_intersection"], row["self_intersecting_faces"]),
                 _percent(row["flipped"], row["flipped_faces"]), *(_range(row["range"][a]) for a in AXES),
                 "yes" if row["border_zero"] else "NO", clip]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    if rows:
        scored = [row["clip_score"] for row in rows if row["clip_score"] is not None]
        mean = [f"**mean of {len(rows)}**", *("" for _ in extra), "",
                f"{100 * np.mean([row['self_intersection'] for row in rows]):.2f} %",
                f"{100 * np.mean([row['flipped'] for row in rows]):.2f} %", "", "", "",
                f"{sum(row['border_zero'] for row in rows)}/{len(rows)}",
                f"{np.mean(scored):.4f} ({len(scored)} scored)" if scored else "-"]
        lines.append("| " + " | ".join(mean) + " |")
    return "\n".join(lines) + "\n"


def report_paths(out) -> tuple[Path, Path]:
    """REPORT.json and REPORT.md for ``--out REPORT`` (a .json or .md suffix given is dropped)."""
    out = Path(out)
    if out.suffix.lower() in (".json", ".md"):
        out = out.with_suffix("")
    check_output_path(out)
    return out.with_name(out.name + ".json"), out.with_name(out.name + ".md")


def write_report(out, report: dict, markdown: str) -> tuple[Path, Path]:
    """Writes ``report`` as REPORT.json and ``markdown`` as REPORT.md, each atomically."""
    json_path, md_path = report_paths(out)
    with atomic_path(json_path) as tmp:
        tmp.write_text(json.dumps(report, indent=2) + "\n")
    with atomic_path(md_path) as tmp:
        tmp.write_text(markdown)
    return json_path, md_path
