"""Axis conventions of VDM files, as pure maps between a preset's channels and Blender's.

Every preset keeps the image layout of SPEC section 3 (row 0 the brush's +Y edge, column 0 its
-X edge) and differs only in what the channels mean, so a preset is one 3x3 matrix M with
``blender_rgb = M @ file_rgb``. All the matrices are rotations (det +1), so a brush converted
to and from Blender's convention keeps its shape and handedness; M^-1 = M^T.

- ``blender``: R = brush X (image right), G = brush Y (image up), B = the surface normal.
- ``text2vdm``: the authors' released EXRs. Their base plane (``base_mesh/plane.obj``) lies in
  XZ with normal +Y, normalised to [-1, 1]^2, and is baked by rasterising its UVs with
  nvdiffrast, whose row 0 is clip y = -1 (their code flips v first). Working that through,
  their pixel (i, j) rests at x = 1 - (2j + 1)/W, z = 1 - (2i + 1)/H and stores the (x, y, z)
  offset in (R, G, B). Blender puts the same pixel at X = -1 + (2j + 1)/W = -x and
  Y = 1 - (2i + 1)/H = z, so the brush frame is X = -x, Y = z, normal = y:
  (R, G, B)_blender = (-R, B, G)_text2vdm.
- ``3dcoat``: Blender's axes. 3D-Coat treats only 32-bit EXRs as VDMs (its manual), so
  ``export`` refuses ``half=True`` for it; 3D-Coat has its own "flip X/Y components" switches,
  and ``flip_x`` / ``flip_y`` here do the same on export (negate the written R / G).
"""
import numpy as np

from .errors import InputError

MATRICES = {
    "blender": np.eye(3, dtype=np.float32),
    "text2vdm": np.array([[-1, 0, 0], [0, 0, 1], [0, 1, 0]], np.float32),
    "3dcoat": np.eye(3, dtype=np.float32),
}
PRESETS = tuple(MATRICES)
INIT_PRESETS = ("blender", "text2vdm")  # the channels an initial shape can be read in

# A mesh file's up axis, by Blender's exporters' names (NEGATIVE_Y for -Y: a flag's value cannot
# start with a dash); "auto" reads it from the mesh or, for a view, from the file's kind.
UP_AXES = ("auto", "X", "Y", "Z", "NEGATIVE_X", "NEGATIVE_Y", "NEGATIVE_Z")
# Blender's OBJ exporter writes Y up, as ZBrush's and 3D-Coat's do; its PLY exporter Z up (SPEC section 6).
FILE_UP = {".obj": "Y", ".ply": "Z"}
MESH_FRAMES = ("auto", "brush")  # a mesh read in the frame its border shows, or as it is


def check_preset(preset: str, name: str = "axes") -> str:
    """``preset``, one of PRESETS; else an InputError naming keyword ``name``."""
    if preset not in MATRICES:
        raise InputError.bad_value(name, preset, f"one of {', '.join(PRESETS)}")
    return preset


def to_blender(vdm: np.ndarray, preset: str) -> np.ndarray:
    """(R, R, 3) VDM in ``preset``'s channels -> the same brush in Blender's channels."""
    return (vdm @ MATRICES[check_preset(preset)].T).astype(np.float32)


def from_blender(vdm: np.ndarray, preset: str, flip_x: bool = False, flip_y: bool = False) -> np.ndarray:
    """(R, R, 3) VDM in Blender's channels -> ``preset``'s channels, then R and/or G negated."""
    flips = np.diag([-1.0 if flip_x else 1.0, -1.0 if flip_y else 1.0, 1.0]).astype(np.float32)
    return (vdm @ (flips @ MATRICES[check_preset(preset)].T).T).astype(np.float32)


def rotation(up: str) -> np.ndarray:
    """(3, 3) the rotation taking the file's axis ``up`` ('Y', 'NEGATIVE_X', ...) onto +Z about the
    axis square to both (about X for -Z): brush = rotation @ file."""
    axis = np.zeros(3)
    axis["XYZ".index(up[-1])] = -1.0 if up.startswith("NEGATIVE_") else 1.0
    if abs(axis[2]) == 1:
        return np.diag([1.0, axis[2], axis[2]])
    k = np.cross(axis, [0.0, 0.0, 1.0])  # unit: axis is square to Z
    turn = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + turn + turn @ turn  # Rodrigues' formula at 90 degrees
