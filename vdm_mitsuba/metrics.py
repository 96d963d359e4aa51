"""Quality figures of a brush (paper section 4.2) as plain functions over arrays.

Mesh self-intersection is the paper's: self-intersecting faces / all faces, as PyMeshLab finds
them (the library the authors' figures come from; VCG's per-face test behind MeshLab's "Select
Self Intersecting Faces"), computed by vdm_mitsuba.intersect, which gives PyMeshLab's faces
(tests/test_metrics.py holds it to PyMeshLab) without loading Qt into the process: PyMeshLab
loaded first in a thread other than the main one made the interpreter abort at exit. Faces
that share an edge never count; faces that share one vertex count only if the rest of one
crosses the other. Exactly coplanar overlaps are not found by that test, which is one reason
``flipped_faces`` is reported beside it: a grid face folded over in the plane faces -Z.

The geometry CLIP score is the cosine similarity between CLIP's embeddings of the prompt and
of shaded uniform-albedo renders (RichDreamer's measure, cited by the paper), averaged over
the views; see ``clip_similarities`` and vdm_mitsuba/clip.py.
"""
import numpy as np

from .intersect import self_intersecting_faces
from .meshes import face_normals
from .vdm import border_pixels

AXES = ("x", "y", "z")


def self_intersection_ratio(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Self-intersecting faces / all faces, in [0, 1] (the paper's figure, times 100 for %)."""
    return float(self_intersecting_faces(vertices, faces).mean())


def flipped_faces(vertices: np.ndarray, faces: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(F,) bool: faces whose normal points against ``up`` (the brush plane's +Z normal).

    On the grid mesh (counter-clockwise seen from +Z at rest) a face turned over, by a fold or
    an overhang seen from below, has its normal against +Z.
    """
    return face_normals(vertices, faces) @ np.asarray(up, np.float64) < 0


def displacement_range(vdm: np.ndarray) -> np.ndarray:
    """(3, 2) [min, max] of an (R, R, 3) VDM per axis (x, y, z = normal), brush radii."""
    flat = np.asarray(vdm, np.float64).reshape(-1, 3)
    return np.stack([flat.min(axis=0), flat.max(axis=0)], axis=1)


def border_is_zero(vdm: np.ndarray) -> bool:
    """Whether the outer ring of pixels of an (R, R, 3) VDM is exactly zero (Blender repeats it)."""
    return bool(np.all(border_pixels(np.asarray(vdm)) == 0))


def clip_similarities(images: np.ndarray, text: str, clip) -> np.ndarray:
    """(N,) cosine similarity between CLIP's embedding of ``text`` and of each image.

    images : (N, H, W, 3) float in [0, 1].  clip : a vdm_mitsuba.clip.Clip.
    """
    import torch

    inputs = clip.processor(text=[text], images=list(np.asarray(images, np.float32)), return_tensors="pt",
                            padding=True, do_rescale=False)
    with torch.no_grad():
        out = clip.model(**{k: v.to(clip.model.device) for k, v in inputs.items()})
    # image_embeds and text_embeds come out L2-normalised, so the dot product is the cosine
    return (out.image_embeds @ out.text_embeds.T)[:, 0].float().cpu().numpy()
