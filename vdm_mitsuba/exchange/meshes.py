"""Triangle meshes on disk: PLY (exchange.ply) and OBJ (exchange.obj) read through pyvista
with every fault one InputError, and PLY, OBJ and GLB written atomically."""
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..meshes import polygon_edges, polygon_sides, split_quads, triangle_edges, vertex_normals
from .atomic import atomic_path
from .images import read_vtk
from .obj import check_obj
from .ply import PlyMesh, read_ply

MESH_SUFFIXES = (".ply", ".obj")


class MeshFile(NamedTuple):
    """A mesh as a file holds it: its polygons split into triangles, their edges kept."""

    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) uint32 triangles
    uvs: np.ndarray | None  # (V, 2) float32 texture coordinates, or None if the file has none
    edges: np.ndarray  # (E, 2) int64 the polygons' own edges, without the diagonals the split adds
    # (F,) int64 the file's polygon each triangle came from, numbered as the program that wrote the
    # file numbers its faces (Blender's polygon indices); None: each triangle is its own polygon
    polygons: np.ndarray | None = None


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float32 vertices and (F, 3) uint32 triangles of a PLY or OBJ file (polygons split)."""
    vertices, faces, *_ = read_mesh_file(path)
    return vertices, faces


def read_mesh_uvs(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``read_mesh`` plus the (V, 2) float32 texture coordinates, or None if the file has none."""
    vertices, faces, uvs, *_ = read_mesh_file(path)
    return vertices, faces, uvs


def read_mesh_file(path) -> MeshFile:
    """The mesh in a PLY or OBJ file (vdm_mitsuba.exchange.meshes.MeshFile).

    OBJ ``vt`` (with ``f v/vt``) and PLY vertex properties ``s t``, ``u v`` or ``texture_u
    texture_v`` are read; VTK's OBJ reader duplicates a vertex whose corners carry different
    ``vt`` or ``vn``. PLY is read by vdm_mitsuba.exchange.ply, OBJ checked by vdm_mitsuba.exchange.obj before VTK
    reads it: a broken file is one InputError, never a crash or VTK's log.
    """
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"{path}: expected a mesh file ending in {' or '.join(MESH_SUFFIXES)}")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() == ".ply":
        ply = read_ply(path)
        if ply.sizes.max(initial=3) <= 4:  # a sculpt's triangles and quads: no VTK (Blender's Python has none)
            return ply_mesh_file(path, ply)
        mesh = ply_polydata(ply)
    else:
        check_obj(path)
        mesh = read_vtk(path, "OBJ mesh")
    import pyvista as pv

    if not isinstance(mesh, pv.PolyData):
        mesh = mesh.extract_surface()
    edges = polygon_edges(mesh)
    # cells are numbered points, lines, then polygons; the triangles keep their polygon's number
    mesh.cell_data["vdm_mitsuba_polygon"] = np.arange(mesh.n_cells) - (mesh.n_verts + mesh.n_lines)
    mesh = mesh.triangulate()
    if mesh.n_points == 0 or mesh.n_cells == 0:
        raise InputError(f"{path}: expected a mesh with triangles, "
                         f"found {mesh.n_points} vertices and {mesh.n_cells} faces")
    vertices = np.asarray(mesh.points, np.float32)
    if not np.isfinite(vertices).all():
        raise InputError(f"{path}: expected finite vertex positions, found NaN or Inf")
    faces = mesh.faces.reshape(-1, 4)[:, 1:]
    uvs = mesh.active_texture_coordinates
    if uvs is not None:
        uvs = np.asarray(uvs, np.float32)
        if not np.isfinite(uvs).all():
            raise InputError(f"{path}: expected finite texture coordinates, found NaN or Inf")
    polygons = np.asarray(mesh.cell_data["vdm_mitsuba_polygon"], np.int64)[mesh.n_cells - len(faces):]
    return MeshFile(vertices, faces.astype(np.uint32), uvs, edges, polygons)


def ply_mesh_file(path: Path, ply: PlyMesh) -> MeshFile:
    """The MeshFile of a checked PLY mesh of triangles and quads, split as VTK splits them."""
    faces, polygons = split_quads(ply.vertices, ply.corners, ply.sizes)
    if len(ply.vertices) == 0 or len(faces) == 0:
        raise InputError(f"{path}: expected a mesh with triangles, "
                         f"found {len(ply.vertices)} vertices and {len(faces)} faces")
    if not np.isfinite(ply.vertices).all():
        raise InputError(f"{path}: expected finite vertex positions, found NaN or Inf")
    if ply.uvs is not None and not np.isfinite(ply.uvs).all():
        raise InputError(f"{path}: expected finite texture coordinates, found NaN or Inf")
    return MeshFile(ply.vertices, faces.astype(np.uint32), ply.uvs, polygon_sides(ply.corners, ply.sizes), polygons)


def mesh_from_arrays(mesh, name: str, expected: str = "a path or a (vertices, faces) pair") -> MeshFile:
    """A (vertices (V, 3), faces (F, 3)) pair as a MeshFile (float32 vertices, uint32 triangles,
    each its own polygon), or an InputError naming ``name`` saying what was ``expected``."""
    try:
        vertices, faces = (np.asarray(a) for a in mesh)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected {expected}") from None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3 or not len(faces):
        raise InputError(f"{name}: expected vertices (V, 3) and triangles (F, 3), "
                         f"got {vertices.shape} and {faces.shape}")
    if not np.isfinite(vertices).all() or faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"{name}: expected finite vertices and face indices below {len(vertices)}")
    faces = faces.astype(np.uint32)
    return MeshFile(vertices.astype(np.float32), faces, None, triangle_edges(faces))


def ply_polydata(ply: PlyMesh):
    """The pyvista PolyData of a checked PLY mesh (vdm_mitsuba.exchange.ply), its polygons as the file has them."""
    import pyvista as pv

    count_at = np.cumsum(ply.sizes) - ply.sizes + np.arange(len(ply.sizes))  # each polygon's size, then its corners
    cells = np.empty(len(ply.corners) + len(ply.sizes), np.int64)
    corner = np.ones(len(cells), bool)
    corner[count_at] = False
    cells[count_at], cells[corner] = ply.sizes, ply.corners
    mesh = pv.PolyData(ply.vertices, cells if len(cells) else None)
    if ply.uvs is not None:
        mesh.active_texture_coordinates = ply.uvs
    return mesh


def write_ply(path, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray = None) -> Path:
    """Writes a binary PLY atomically; ``uvs`` (V, 2), if given, become vertex properties ``u v``."""
    import pyvista as pv

    if Path(path).suffix.lower() != ".ply":
        raise InputError(f"{path}: expected a file name ending in .ply")
    mesh = pv.PolyData(np.asarray(vertices, np.float32),
                       np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64))
    if uvs is not None:
        mesh.active_texture_coordinates = np.asarray(uvs, np.float32)
    with atomic_path(path) as tmp:
        mesh.save(str(tmp), binary=True)
    return Path(path)


def write_obj(path, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray = None) -> Path:
    """Writes a Wavefront OBJ atomically; ``uvs`` (V, 2), if given, become one ``vt`` per vertex."""
    if Path(path).suffix.lower() != ".obj":
        raise InputError(f"{path}: expected a file name ending in .obj")
    corners = np.asarray(faces, np.int64) + 1  # OBJ counts from 1
    with atomic_path(path) as tmp, open(tmp, "w") as out:
        out.write("# vdm-mitsuba: displaced brush plane, +Z the normal, 1 unit = 1 brush radius\n")
        np.savetxt(out, np.asarray(vertices, np.float32), fmt="v %.7g %.7g %.7g")
        if uvs is None:
            np.savetxt(out, corners, fmt="f %d %d %d")
        else:
            np.savetxt(out, np.asarray(uvs, np.float32), fmt="vt %.7g %.7g")
            np.savetxt(out, np.repeat(corners, 2, axis=1), fmt="f %d/%d %d/%d %d/%d")
    return Path(path)


def write_mesh(path, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray = None) -> Path:
    """Writes a PLY or OBJ by ``path``'s suffix, with ``uvs`` (V, 2) if given."""
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path}: expected a mesh file name ending in {' or '.join(MESH_SUFFIXES)}")
    if suffix == ".obj":
        return write_obj(path, vertices, faces, uvs)
    return write_ply(path, vertices, faces, uvs)


def write_glb(path, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """Writes a binary glTF 2.0 (GLB) atomically, for web viewers: positions, smooth normals and
    triangles. Brush space (+Z the normal) becomes glTF's +Y up: (x, y, z) -> (x, z, -y).
    ``colors`` (V, 3) in [0, 1]: vertex colours shown as they are (KHR_materials_unlit), so a
    shading baked into them looks the same in every viewer."""
    import json
    import struct

    if Path(path).suffix.lower() != ".glb":
        raise InputError(f"{path}: expected a file name ending in .glb")
    to_gltf = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], np.float32)  # (x, y, z) -> (x, z, -y)
    positions = np.ascontiguousarray(np.asarray(vertices, np.float32) @ to_gltf.T)
    normals = np.ascontiguousarray(vertex_normals(np.asarray(vertices), faces).astype(np.float32) @ to_gltf.T)
    indices = np.ascontiguousarray(np.asarray(faces, np.uint32).ravel())
    blobs = [positions.tobytes(), normals.tobytes(), indices.tobytes()]  # each a multiple of 4 bytes
    if colors is not None:
        blobs.append(np.ascontiguousarray(np.asarray(colors, np.float32).reshape(len(positions), 3)).tobytes())
    offsets = np.cumsum([0] + [len(b) for b in blobs])
    views = [{"buffer": 0, "byteOffset": int(offsets[k]), "byteLength": len(b)} for k, b in enumerate(blobs)]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": len(positions), "type": "VEC3",
         "min": positions.min(axis=0).tolist(), "max": positions.max(axis=0).tolist()},
        {"bufferView": 1, "componentType": 5126, "count": len(normals), "type": "VEC3"},
        {"bufferView": 2, "componentType": 5125, "count": len(indices), "type": "SCALAR"},
    ]
    primitive = {"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}
    document = {
        "asset": {"version": "2.0", "generator": "vdm-mitsuba"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}], "buffers": [{"byteLength": int(offsets[-1])}], "bufferViews": views,
        "accessors": accessors, "meshes": [{"primitives": [primitive]}],
    }
    if colors is not None:
        accessors.append({"bufferView": 3, "componentType": 5126, "count": len(positions), "type": "VEC3"})
        primitive.update(attributes={**primitive["attributes"], "COLOR_0": 3}, material=0)
        document.update(extensionsUsed=["KHR_materials_unlit"], materials=[{
            "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0, "roughnessFactor": 1},
            "extensions": {"KHR_materials_unlit": {}}, "doubleSided": True}])
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)  # chunks are 4-byte aligned; JSON pads with spaces
    binary = b"".join(blobs)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(binary), 0x004E4942) + binary
    with atomic_path(path) as tmp:
        tmp.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks)
    return Path(path)
