"""Prompt files: one prompt a line, a line's own run options after a ``|``.

    A dragon skin surface with many scales
    A horn++ of a deer | init=spike mask=d_mask.png mask_ratio=1
    A human ear | init="shapes/ear init.exr" mask=f_mask.png iterations=4000

Overrides are ``keyword=value`` pairs with the keywords of ``vm.generate`` (shell quoting for
spaces), each value read by its run option (``RunOption.parse``). Relative ``init`` and
``mask`` paths are read from the prompt file's folder. The model, device and precision are the
batch's (one loaded model serves every prompt). An empty line or a repeated one is refused.
Each entry is named by a slug of its prompt (vdm_mitsuba.runs.folder.slug), made unique.
"""
import shlex
from dataclasses import dataclass, field
from pathlib import Path

from ..config import run_options
from ..errors import InputError
from ..naming import slug

PATH_KEYWORDS = ("init", "mask")  # overrides naming files (read from the prompt file's folder)
SHARED_KEYWORDS = ("model", "device", "precision")  # one loaded model per batch: not per line
_NOT_FILES = {"init": ("zero", "spike"), "mask": ("",)}


@dataclass(frozen=True)
class Entry:
    """One brush of a batch: its prompt, file stem in DIR, where it came from (for messages) and
    its run options for it alone (``vm.generate`` keywords)."""

    prompt: str
    name: str
    where: str = ""  # e.g. 'prompts.txt line 3'
    overrides: dict = field(default_factory=dict)


def unique_names(stems: list[str]) -> list[str]:
    """``stems`` with a _2, _3 ... added to the second and later of any repeated one."""
    seen, names = {}, []
    for stem in stems:
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}_{seen[stem]}")
    return names


def absolute(keyword: str, value, folder: Path):
    """An ``init`` or ``mask`` file as an absolute path (relative ones read from ``folder``), so
    the brush's TOML and a Ray worker elsewhere find it; other values as they are."""
    if keyword not in PATH_KEYWORDS or not isinstance(value, str) or value in _NOT_FILES[keyword]:
        return value
    return str((folder / value).resolve())


def parse_overrides(text: str, where: str, folder: Path) -> dict:
    """The ``keyword=value`` pairs after a line's ``|`` as ``vm.generate`` keywords, typed."""
    options = {option.keyword: option for option in run_options("generate")}
    try:
        pairs = shlex.split(text)
    except ValueError as err:
        raise InputError(f"{where}: {text.strip()!r}: {err}") from None
    if not pairs:
        raise InputError(f"{where}: expected keyword=value overrides after '|'")
    overrides = {}
    for pair in pairs:
        keyword, sign, value = pair.partition("=")
        if not sign or keyword not in options:
            raise InputError(f"{where}: {pair!r}: expected keyword=value with a generate keyword "
                             f"({', '.join(k for k in options if k not in SHARED_KEYWORDS)})")
        if keyword in SHARED_KEYWORDS:
            raise InputError(f"{where}: {keyword}= is set for the whole batch (one loaded model), not per line")
        try:
            overrides[keyword] = absolute(keyword, options[keyword].parse(value), folder)
        except InputError as err:
            raise err.at(where) from None
    return overrides


def read_lines(path) -> list[str]:
    """The lines of text file ``path``; an unreadable or empty file is an InputError."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: expected a readable UTF-8 text file, one prompt a line ({err})") from None
    if not lines:
        raise InputError(f"{path}: expected one prompt a line, the file is empty")
    return lines


def parse_prompts(lines: list[str], path: Path) -> list[Entry]:
    """The entries of prompt-file lines (module docstring) read from ``path``: an empty line, a
    repeated line or a bad override is an InputError naming the line."""
    parsed, seen = [], {}
    for number, line in enumerate(lines, 1):
        where = f"{path} line {number}"
        prompt, bar, rest = line.partition("|")
        prompt = " ".join(prompt.split())
        if not prompt:
            raise InputError(f"{where} is {'empty' if not line.strip() else 'an override without a prompt'}; "
                             "expected one prompt on every line")
        overrides = parse_overrides(rest, where, Path(path).parent) if bar else {}
        key = (prompt.lower(), tuple(sorted(overrides.items())))
        if key in seen:
            raise InputError(f"{where} repeats line {seen[key]} ({prompt!r})")
        seen[key] = number
        parsed.append((prompt, where, overrides))
    names = unique_names([slug(prompt) for prompt, _, _ in parsed])
    return [Entry(prompt, name, where, overrides)
            for (prompt, where, overrides), name in zip(parsed, names, strict=True)]


def read_prompts(path) -> list[Entry]:
    """The entries of prompt file ``path`` (module docstring)."""
    return parse_prompts(read_lines(path), Path(path))
