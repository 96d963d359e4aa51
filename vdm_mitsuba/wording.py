"""Messages as data: a line for people made of text and the keywords it names, so that each
door names a keyword its own way (the API by its keyword, the command line by its flag, the
studio and the Blender add-on by the field's label) without reading it back out of the prose.

    line = Words(named("device", "cuda"), ": no CUDA device is available here; use ", hint("device", "cpu"))
    str(line)                    # "device cuda: no CUDA device is available here; use device='cpu'"
    line.worded(by_label({"device": "Device"}))
                                 # "Device cuda: no CUDA device is available here; use Device = 'cpu'"

A ``Words`` is the str of its API wording, so it goes wherever a line went. Standard library
only: the Blender add-on carries this module (vdm_mitsuba.blender.extension) to word the
errors the command line hands it as data (``Words.fields``, ``Words.from_fields``).
"""
from typing import Callable, NamedTuple

# How a message names a keyword, as the API writes it:
SETTING = "setting"  # a value given: ``render_res = 8``
NAMED = "named"  # a thing given by the keyword: ``device cuda``, ``model owner/name``
BARE = "bare"  # the keyword alone: ``resume``
HINT = "hint"  # a value to give instead, as a Python call writes it: ``device='cpu'``
FORMS = (SETTING, NAMED, BARE, HINT)
ABSENT = object()  # the value of a keyword named without one, or with a placeholder (``model=ID``)


class Named(NamedTuple):
    """A keyword a message names: its ``form``, the value as the message writes it (``text``)
    and the value itself (ABSENT when there is none, or a placeholder stands for it)."""

    keyword: str
    form: str
    text: str = ""
    value: object = ABSENT

    def words(self, name: str, spaced: bool = False) -> str:
        """This keyword written as ``name`` with its value; ``spaced`` writes a hint as a
        setting (``Device = 'cpu'``), as a form's label reads."""
        if self.form == BARE:
            return name
        if self.form == NAMED:
            return f"{name} {self.text}"
        return f"{name}{' = ' if spaced or self.form == SETTING else '='}{self.text}"


def setting(keyword: str, value, text: str | None = None) -> Named:
    """``keyword = value``: the value given, as Python writes it unless ``text`` says how."""
    return Named(keyword, SETTING, repr(value) if text is None else text, value)


def named(keyword: str, value, text: str | None = None) -> Named:
    """``keyword value``: the thing given by ``keyword`` (a path, a model id), as it is written."""
    return Named(keyword, NAMED, str(value) if text is None else text, value)


def bare(keyword: str) -> Named:
    """``keyword`` alone."""
    return Named(keyword, BARE)


def hint(keyword: str, value=ABSENT, text: str | None = None) -> Named:
    """``keyword=value``: what to give instead; ``text`` a placeholder (``model=ID``) for no value."""
    return Named(keyword, HINT, repr(value) if text is None else text, value)


# A door's names: the words for a keyword a message names, or None to keep the API's.
Namer = Callable[[Named], str | None]


class Words(str):
    """A line of text and Named keywords, whose str is the API's wording; a Words among the
    parts adds its own parts."""

    parts: tuple

    def __new__(cls, *parts):
        flat = []
        for piece in (piece for part in parts for piece in (part.parts if isinstance(part, Words) else (part,))):
            if isinstance(piece, str) and flat and isinstance(flat[-1], str):
                flat[-1] += piece  # one text between two keywords
            elif piece != "":
                flat.append(piece)
        line = super().__new__(cls, "".join(part.words(part.keyword) if isinstance(part, Named) else part
                                            for part in flat))
        line.parts = tuple(flat)
        return line

    def __reduce__(self):  # pickled (a Ray task's result) as its parts
        return (Words, self.parts)

    def named(self) -> list[Named]:
        return [part for part in self.parts if isinstance(part, Named)]

    def worded(self, name: Namer) -> str:
        """The line with each keyword as ``name`` words it (its API words where ``name`` gives None)."""
        return "".join(part if isinstance(part, str) else (name(part) or part.words(part.keyword))
                       for part in self.parts)

    def fields(self) -> list:
        """The parts as JSON: text, or {keyword, form, text} for a keyword."""
        return [part if isinstance(part, str) else {"keyword": part.keyword, "form": part.form, "text": part.text}
                for part in self.parts]

    @classmethod
    def from_fields(cls, fields: list) -> "Words":
        """The Words of ``fields`` (``Words.fields``); the values are their text."""
        return cls(*(part if isinstance(part, str) else Named(part["keyword"], part["form"], part["text"])
                     for part in fields))


def by_label(labels: dict) -> Namer:
    """A form's names: each keyword by its field's label (``labels``: keyword -> label), its
    value as the API writes it (``Iterations = 0``, ``use Device = 'cpu'``)."""
    def name(part: Named) -> str | None:
        label = labels.get(part.keyword)
        return None if label is None else part.words(label, spaced=True)
    return name
