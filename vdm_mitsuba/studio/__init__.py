"""``vdm-mitsuba studio``: the paper's shape-control interface as a local web page (Gradio).

The supplementary's "Interface Design for Shape Control" lets the artist draw the initial VDM
and the region mask; here the page also runs, watches, stops and resumes runs and keeps the
finished brushes. A run is a folder under OUT/runs written by the Python API exactly as the CLI
writes it, and every tab of every browser sees the same runs.

    service.py  the runs and what can be done with them (no Gradio): StudioService
    runs.py     the run folders and the worker that runs them in order: RunQueue
    timer.py    what the page's timer changes, a pure function of the runs and the page
    tabs.py     the page's parts: forms.py their settings, words.py their messages, views.py
                their pictures, canvas.py the shape canvas
    page.py     the page, its timer and API endpoints: Studio
"""


def __getattr__(name):  # Studio imports Gradio: only when the page is asked for
    if name == "Studio":
        from .page import Studio

        return Studio
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
