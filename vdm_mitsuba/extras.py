"""The optional parts of the package (pyproject.toml's extras) and the modules each brings.

The core (``pip install vdm-mitsuba``) makes brushes from sculpts and files; the text guidance,
the studio and Ray are extras, and a command that needs one names it in one line before any work
(``check_extras``)."""
import importlib.util

from .errors import InputError

# extra: (what it is for, the top-level modules it installs)
EXTRAS = {
    "text": ("the text guidance (Stable Diffusion, Compel's prompt weights, CLIP)",
             ("diffusers", "transformers", "compel", "accelerate")),
    "studio": ("the studio's web page", ("gradio",)),
    "ray": ("batches on a Ray cluster", ("ray",)),
}


def missing_modules(extra: str) -> list[str]:
    """The modules of ``extra`` that are not installed here."""
    return [name for name in EXTRAS[extra][1] if importlib.util.find_spec(name) is None]


def check_extras(what: str, extras) -> None:
    """Refuses ``what`` (a command, as the artist typed it) in one line naming the first of
    ``extras`` that is not installed, and the pip command that installs it."""
    for extra in extras:
        missing = missing_modules(extra)
        if missing:
            raise InputError(f"{what} needs {EXTRAS[extra][0]}, which is not installed ({', '.join(missing)} "
                             f"missing): pip install \"vdm-mitsuba[{extra}]\"")
