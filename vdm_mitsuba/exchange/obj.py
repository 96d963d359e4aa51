"""Wavefront OBJ files checked before VTK reads them, so a broken file is one line.

VTK's OBJ reader writes past its arrays (the process dies: ``malloc(): invalid size``) when a
face names a vertex, texture coordinate or normal the file does not have, as a line lost to
corruption makes the last faces do; this check reads only the counts and the face corners.
"""
import re
from pathlib import Path

import numpy as np

from ..errors import InputError

KINDS = {b"v": "vertex", b"vt": "texture coordinate", b"vn": "normal"}  # what a corner's numbers name
CORNER = re.compile(rb"(-?\d+)(?:/(-?\d*)(?:/(-?\d*))?)?")  # v, v/vt, v//vn or v/vt/vn
_ONE = rb"-?\d+(?:/-?\d*(?:/-?\d*)?)?"  # nested, so each corner matches one way only
FACES = re.compile(rb"\s*(?:" + _ONE + rb"(?:\s+" + _ONE + rb")*)?\s*")  # corners apart, nothing else


def check_obj(path) -> None:
    """Raises InputError naming ``path`` and the first face corner that names an element the file
    lacks (OBJ counts from 1; relative, negative numbers are refused as VTK reads them wrong)."""
    data = Path(path).read_bytes()
    counts = {kind: len(re.findall(rb"^" + kind + rb"[ \t]", data, re.M)) for kind in KINDS}
    if not _all_corners_known(data, counts):
        _first_unknown_corner(path, data, counts)


def _all_corners_known(data: bytes, counts: dict) -> bool:
    """Whether every face corner is well formed and names elements the file has: one pass over
    all corners at once (the usual case)."""
    faces = b"\n".join(re.findall(rb"^f[ \t]+(.*?)\s*$", data, re.M))
    if not FACES.fullmatch(faces):
        return False
    corners = np.array(CORNER.findall(faces), "S").reshape(-1, 3)
    for slot, kind in enumerate(KINDS):
        given = corners[:, slot][corners[:, slot] != b""]
        numbers = given.astype(np.int64) if len(given) else np.zeros(0, np.int64)
        if len(numbers) and not (1 <= numbers.min() and numbers.max() <= counts[kind]):
            return False
    return True


def _first_unknown_corner(path, data: bytes, counts: dict) -> None:
    """Raises InputError for the first face corner ``_all_corners_known`` refused, with its line."""
    for number, line in _face_lines(data):
        for token in line.split()[1:]:
            corner = CORNER.fullmatch(token)
            if corner is None:
                raise InputError(f"{path}: line {number}: face corner {token.decode('latin-1')[:20]!r}: "
                                 "expected v, v/vt, v//vn or v/vt/vn numbers")
            for kind, index in zip(KINDS, corner.groups(), strict=True):
                if index and not 1 <= int(index) <= counts[kind]:
                    raise InputError(f"{path}: line {number}: a face uses {KINDS[kind]} {int(index)}, but the "
                                     f"file has {counts[kind]} ({kind.decode()} lines, numbered from 1)")


def _face_lines(data: bytes):
    """(line number, line) of each face line, found without a loop over the others."""
    starts = [m.start() for m in re.finditer(rb"^f[ \t]", data, re.M)]
    line_numbers = np.searchsorted(np.flatnonzero(np.frombuffer(data, np.uint8) == ord("\n")), starts) + 1
    for start, number in zip(starts, line_numbers, strict=True):
        end = data.find(b"\n", start)
        yield int(number), data[start:end if end >= 0 else len(data)]
