"""What a brush is called and how big tools take it, wherever it goes: a file stem from a
prompt or a name (``slug``), its name in Blender (its prompt, else its file's stem) and the
pixel sizes sculpting tools take (Blender's VDM Brush Baker's).

Standard library only: the Blender add-on carries this module (vdm_mitsuba.blender.extension),
so its brushes, files and sizes are named by the same rules as the CLI's, the studio's and a batch's.
"""
import re
from pathlib import Path

# The sizes Blender's VDM Brush Baker offers; GPU and tool importers are happiest with them.
RESOLUTIONS = (128, 256, 512, 1024, 2048)


def slug(text: str) -> str:
    """A file stem from a prompt or a name: 'A horn++ of a deer' -> 'a_horn_of_a_deer' (60 characters at most)."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")[:60].rstrip("_") or "brush"


def tool_resolution(resolution: int) -> int:
    """The size sculpting tools take (RESOLUTIONS) nearest at or above ``resolution`` pixels, at most the largest."""
    return next((size for size in RESOLUTIONS if size >= resolution), RESOLUTIONS[-1])


def config_path(exr) -> Path:
    """The run config a brush EXR has beside it (BRUSH.toml)."""
    return Path(exr).with_suffix(".toml")


def prompt_of(tables: dict) -> str | None:
    """The prompt of a run config's tables ([guidance] prompt), if it has a non-blank one."""
    guidance = tables.get("guidance")
    prompt = guidance.get("prompt") if isinstance(guidance, dict) else None
    return prompt if isinstance(prompt, str) and prompt.strip() else None


def config_prompt(exr, read) -> str | None:
    """The prompt of the run config beside brush ``exr``, if it has one; ``read`` gives a TOML
    file's tables (the package's raises InputError for one it cannot read, the Blender add-on's
    gives none, so the brush is named by its file)."""
    config = config_path(exr)
    return prompt_of(read(config)) if config.is_file() else None


def brush_name(exr, prompt: str | None) -> str:
    """A brush's name: its prompt (whitespace collapsed) when it has one, else the EXR's file stem."""
    return " ".join(prompt.split()) if prompt else Path(exr).stem
