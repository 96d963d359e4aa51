"""The panel's weights line: the prompt's Compel weights, or its syntax error, from a
``prompt-weights`` run started as the prompt changes."""
import json
import shutil

import bpy

from .folders import labels, new_folder, preferences
from .runs import Run, cli


def check_prompt(settings_group):
    """Starts ``prompt-weights`` for the panel's prompt; its answer lands in the panel's weights line."""
    prompt = settings_group.prompt
    if not prompt.strip():
        settings_group.weights = ""
        return
    if not preferences().guidance:
        settings_group.weights = "Weights: set the text guidance in Preferences (below)"
        return
    folder = new_folder("weights")
    run = Run("weights", folder, [cli("prompt-weights", prompt, guidance=settings_group.guidance)],
              "Weights", labels(settings_group))
    try:
        run.start(bpy.path.abspath(preferences().guidance))
    except OSError as err:
        settings_group.weights = f"the text guidance could not start: {err.strerror}"
        return
    WEIGHTS.append((settings_group, prompt, run))
    if not bpy.app.timers.is_registered(poll_weights):
        bpy.app.timers.register(poll_weights, first_interval=0.3)


WEIGHTS = []  # (settings, prompt, run) of the prompt checks under way


def show_weights(group, prompt: str):
    """A prompt check's finish: its weights in ``group``'s line, if its prompt is still ``prompt``."""
    def finish(run):
        answer = json.loads(run.last_line())
        if group.prompt == prompt:
            group.weights = "  ·  ".join(f"{f['text']} ×{f['weight']:.3g}" for f in answer["fragments"])
    return finish


def poll_weights():
    for check in list(WEIGHTS):
        group, prompt, run = check
        if not run.poll(show_weights(group, prompt)):
            WEIGHTS.remove(check)
            shutil.rmtree(run.folder, ignore_errors=True)
            if run.state == "failed" and group.prompt == prompt:
                group.weights = "Syntax: " + run.reason
    return 0.3 if WEIGHTS else None
