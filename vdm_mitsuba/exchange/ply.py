"""PLY files (ascii and binary) read with their structure checked, so a broken file is one line.

VTK's PLY reader crashes the process (a segmentation fault) on a body shorter than its header
says, a face list's count past the data or a vertex index out of range, and raises tracebacks on
other faults; this reader checks each of those and hands VTK only a valid mesh (vdm_mitsuba.meshes
triangulates it there as before). Format: Paul Bourke's PLY description (an ascii header, then
``element`` blocks of ``property`` scalars and ``property list COUNT ITEM`` lists, in order).
"""
import struct
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError

TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
         "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
         "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}
FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
UV_NAMES = (("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))  # as VTK reads


class Property(NamedTuple):
    name: str
    type: str  # numpy type code of a scalar, or of a list's items
    count: str | None = None  # numpy type code of a list's count; None for a scalar


class Element(NamedTuple):
    name: str
    count: int
    properties: list


class PlyMesh(NamedTuple):
    """vertices (V, 3) float32; polygons: (corners, sizes), (K,) int64 vertex indices of every
    polygon in turn and (F,) int64 how many each has; uvs (V, 2) float32 or None."""

    vertices: np.ndarray
    corners: np.ndarray
    sizes: np.ndarray
    uvs: np.ndarray | None


def read_ply(path) -> PlyMesh:
    """The mesh in PLY file ``path``; raises InputError naming the file and the fault."""
    path = Path(path)
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InputError(f"{path}: expected a PLY file (it starts with 'ply' and has an 'end_header' line)")
    newline = data.find(b"\n", end)
    endian, elements = parse_header(path, data[:end].decode("latin-1"))
    body = data[newline + 1:] if newline >= 0 else b""
    records = read_ascii(path, body, elements) if endian is None else read_binary(path, body, elements, endian)
    return mesh_of(path, records)


def parse_header(path: Path, header: str) -> tuple[str | None, list]:
    """(the binary byte order, or None for ascii; the elements in file order) of a PLY header."""
    endian, elements = "missing", []
    for number, line in enumerate(header.splitlines()[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) == 3 and words[1] in FORMATS:
            endian = FORMATS[words[1]]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append(Element(words[1], int(words[2]), []))
        elif words[0] == "property" and elements and len(words) == 3 and words[1] in TYPES:
            elements[-1].properties.append(Property(words[2], TYPES[words[1]]))
        elif (words[0] == "property" and elements and len(words) == 5 and words[1] == "list"
              and words[2] in TYPES and words[3] in TYPES and TYPES[words[2]][0] in "iu"):
            elements[-1].properties.append(Property(words[4], TYPES[words[3]], TYPES[words[2]]))
        else:
            raise InputError(f"{path}: header line {number} {line.strip()!r}: expected format, element, "
                             "property or comment (a PLY header)")
    if endian == "missing":
        raise InputError(f"{path}: expected a 'format ascii|binary_little_endian|binary_big_endian 1.0' line")
    return endian, elements


def read_binary(path: Path, body: bytes, elements: list, endian: str) -> dict:
    """{element name: {property name: values}} of a binary body; a list's values are (items, sizes)."""
    records, offset = {}, 0
    for element in elements:
        records[element.name], offset = _binary_records(path, body, offset, element, endian)
    return records


def _binary_records(path: Path, body: bytes, offset: int, element: Element, endian: str) -> tuple[dict, int]:
    """An element's records and the offset after them: one view of the bytes when every record's
    lists are as long as the first's (fixed-size records; a triangle mesh's faces), else walked
    record by record (each list's count gives the next offset)."""
    if element.count == 0:
        return {p.name: (np.zeros(0), np.zeros(0, np.int64)) if p.count else np.zeros(0)
                for p in element.properties}, offset
    layout = np.dtype(_record_layout(path, body, offset, element, endian))
    end = offset + element.count * layout.itemsize
    if end <= len(body):
        table = np.frombuffer(body, layout, element.count, offset)
        lists = [p for p in element.properties if p.count is not None]
        if all((table[p.name + "#"] == table[p.name].shape[1]).all() for p in lists):
            return {p.name: (_items(table[p.name].reshape(-1), p), np.full(element.count, table[p.name].shape[1]))
                    if p.count is not None else table[p.name] for p in element.properties}, end
    walked = _walk(body, offset, element, endian)
    if walked is None:
        raise InputError(f"{path}: the file ends inside its {element.count} {element.name} records "
                         "(cut short, or a list longer than its data)")
    return walked


def _walk(body: bytes, offset: int, element: Element, endian: str) -> tuple[dict, int] | None:
    """``_binary_records`` one record at a time (only the counts are read in the loop, the values
    gathered after it); None when the data ends first."""
    counts = [struct.Struct(endian + STRUCT[p.count]) if p.count else None for p in element.properties]
    sizes = [np.dtype(p.type).itemsize for p in element.properties]
    starts, lengths = [[] for _ in element.properties], [[] for _ in element.properties]
    try:
        for _ in range(element.count):
            for k, count in enumerate(counts):
                n = 1
                if count is not None:
                    (n,) = count.unpack_from(body, offset)
                    offset += count.size
                starts[k].append(offset)
                lengths[k].append(n)
                offset += n * sizes[k]
    except struct.error:  # the data ends inside a count
        return None
    if offset > len(body) or any(min(n, default=0) < 0 for n in lengths):
        return None
    data = np.frombuffer(body, np.uint8)
    values = {}
    for k, p in enumerate(element.properties):
        n = np.array(lengths[k], np.int64)
        width = n * sizes[k]
        at = np.repeat(np.array(starts[k], np.int64) - np.cumsum(width) + width, width) + np.arange(width.sum())
        items = data[at].view(endian + p.type)
        values[p.name] = (_items(items, p), n) if p.count is not None else items
    return values, offset


def _record_layout(path: Path, body: bytes, offset: int, element: Element, endian: str) -> list:
    """The numpy fields of ``element``'s first record at ``offset``: each list as its count
    (NAME#) and that many items."""
    fields, at = [], offset
    for p in element.properties:
        kind = np.dtype(endian + (p.count or p.type))
        if at + kind.itemsize > len(body):
            raise InputError(f"{path}: the file ends inside its {element.count} {element.name} records")
        if p.count is None:
            fields.append((p.name, kind))
        else:
            count = max(int(np.frombuffer(body, kind, 1, at)[0]), 0)
            fields += [(p.name + "#", kind), (p.name, endian + p.type, (count,))]
            at += count * np.dtype(p.type).itemsize
        at += kind.itemsize
    return fields


def _items(values: np.ndarray, prop: Property) -> np.ndarray:
    return values.astype(np.int64 if prop.type[0] in "iu" else np.float64)


def _joined(lists: list, prop: Property) -> tuple[np.ndarray, np.ndarray]:
    """A list property's (all items in turn, (R,) int64 how many each record has)."""
    sizes = np.array([len(items) for items in lists], np.int64)
    return _items(np.concatenate(lists) if lists else np.zeros(0), prop), sizes


def read_ascii(path: Path, body: bytes, elements: list) -> dict:
    """{element name: {property name: values}} of an ascii body (one record a line)."""
    lines = [line for line in body.decode("latin-1").splitlines() if line.strip()]
    records, start = {}, 0
    for element in elements:
        rows = lines[start:start + element.count]
        if len(rows) < element.count:
            raise InputError(f"{path}: the file ends after {len(rows)} of its {element.count} {element.name} lines")
        records[element.name] = _ascii_table(rows, element) or _ascii_rows(path, rows, element)
        start += element.count
    return records


def _ascii_table(rows: list, element: Element) -> dict | None:
    """An element's lines read as one table, when they are all numbers and every list is as long
    as the first line's; else None."""
    try:
        table = np.array(" ".join(rows).split(), np.float64)
        first = np.array(rows[0].split(), np.float64) if rows else np.zeros(0)
    except ValueError:
        return None
    columns, at = {}, 0
    for p in element.properties:
        n = int(first[at]) if p.count is not None and at < len(first) else 1
        columns[p.name], at = (at + (p.count is not None), n), at + (p.count is not None) + n
    if not rows or at != len(first) or len(table) != at * len(rows):
        return None
    table = table.reshape(len(rows), at)
    values = {}
    for p in element.properties:
        column, n = columns[p.name]
        if p.count is not None and not (table[:, column - 1] == n).all():
            return None
        items = _items(table[:, column:column + n].reshape(-1), p)
        values[p.name] = (items, np.full(len(rows), n)) if p.count is not None else items
    return values


def _ascii_rows(path: Path, rows: list, element: Element) -> dict:
    """An element's lines read one by one; InputError names the first that does not fit the header."""
    values = {p.name: [] for p in element.properties}
    for number, row in enumerate(rows, start=1):
        words = row.split()
        try:
            for p in element.properties:
                count = int(words.pop(0)) if p.count is not None else 1
                if count < 0 or len(words) < count:
                    raise ValueError
                values[p.name].append(np.array(words[:count], np.float64))
                words = words[count:]
        except (ValueError, IndexError):
            raise InputError(f"{path}: {element.name} line {number} {row.strip()[:60]!r}: expected "
                             f"{', '.join(p.name for p in element.properties)} as its header says") from None
    return {p.name: _joined(values[p.name], p) if p.count is not None
            else _items(np.concatenate(values[p.name] or [np.zeros(0)]), p) for p in element.properties}


def mesh_of(path: Path, records: dict) -> PlyMesh:
    """The vertices, polygons and UVs among a file's records, checked."""
    vertex = records.get("vertex", {})
    if not all(axis in vertex for axis in "xyz"):
        raise InputError(f"{path}: expected a vertex element with x, y and z properties")
    vertices = np.stack([np.asarray(vertex[axis], np.float32) for axis in "xyz"], axis=1)
    face = records.get("face", {})
    indices = face.get("vertex_indices", face.get("vertex_index"))
    corners, sizes = indices if isinstance(indices, tuple) else (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if len(corners) and (corners.min() < 0 or corners.max() >= len(vertices)):
        bad = int(corners.min() if corners.min() < 0 else corners.max())
        raise InputError(f"{path}: a face uses vertex {bad}, but the file has {len(vertices)} vertices "
                         f"(numbered from 0)")
    if (sizes < 3).any():
        raise InputError(f"{path}: face {int(np.argmax(sizes < 3))} has {int(sizes[sizes < 3][0])} corners; "
                         "expected polygons of 3 or more")
    uvs = next((np.stack([np.asarray(vertex[u], np.float32), np.asarray(vertex[v], np.float32)], axis=1)
                for u, v in UV_NAMES if u in vertex and v in vertex), None)
    return PlyMesh(vertices, corners, sizes, uvs)
