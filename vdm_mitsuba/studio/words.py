"""The studio's words: a bad input said in the page's terms (each setting by its field's label, an
upload by its own name), the prompt's weights as the page shows them, and uploads checked as they
arrive."""
import functools
from pathlib import Path

import gradio as gr

from ..errors import InputError
from ..guidance.prompts import check_guidance_prompt, weighted_fragments
from .service import page_names


def prompt_weights(prompt: str, guidance: str) -> str:
    """Markdown of the prompt's words with the weights the run will give them, or what is wrong."""
    if not (prompt or "").strip():
        return "*Type a prompt: `horn++` weighs horn by 1.21, `(dragon horn)1.3` by 1.3.*"
    try:
        check_guidance_prompt(prompt, guidance, "prompt")
    except InputError as err:
        return f"**Syntax:** {err.worded(page_names)}"
    fragments = weighted_fragments(prompt) if guidance == "se-sds" else [(prompt, 1.0)]
    return "Weights: " + " · ".join(f"**{text}** ×{weight:.3g}" if weight != 1 else f"{text} ×1"
                                    for text, weight in fragments)


def upload_path(value) -> str | None:
    """An upload's path (gr.File gives a path, or None when empty)."""
    return str(value) if value else None


def page_words(err: InputError, labels: bool = True, uploads=()) -> str:
    """``err`` as the page says it: with ``labels`` each setting it names by its field's label
    rather than its API keyword (``Iterations = 0: ...``, ``use Device = 'cpu'``: ``page_names``),
    and each of ``uploads`` (the paths of the files the request carried) by its own name, not the
    server's copy of it (Gradio keeps uploads as UPLOADS/<hash>/NAME)."""
    message = err.worded(page_names) if labels else str(err)
    for path in uploads:
        message = message.replace(str(path), Path(path).name)
    return message


def uploads_in(values) -> list[str]:
    """The values that are paths of files uploaded to this page (under Gradio's upload folder)."""
    folder = Path(gr.utils.get_upload_folder())
    return [str(value) for value in values if isinstance(value, (str, Path)) and folder in Path(value).parents]


def errors_to_page(function, labels: bool = True):
    """``function`` showing a bad input as an error in the page (in its words, ``page_words``)
    instead of a traceback; an API endpoint's (``labels`` False) names its keywords."""
    @functools.wraps(function)  # Gradio names the API's parameters from the signature
    def wrapped(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except InputError as err:
            raise gr.Error(page_words(err, labels, uploads_in([*args, *kwargs.values()]))) from None
    return wrapped


def check_upload(check):
    """An upload's ``change`` handler: ``check(path)`` at once, a problem shown as a warning in the
    page's words (the run is refused with the same message if it is still there at Generate)."""
    def on_upload(value):
        if value:
            try:
                check(str(value))
            except InputError as err:
                gr.Warning(page_words(err, uploads=uploads_in([value])))
    return on_upload
