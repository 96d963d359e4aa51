"""The page's pictures: the heights a stroke paints, the snapshots as HTML, and the 3D views of a
brush: a GLB of its mesh shaded as clay (the light baked into vertex colours, so it reads the
same in any viewer and against the page) with an axis marker at the corner, red +X (the way a
lean of 0 degrees points), green +Y, blue +Z (the normal)."""
import numpy as np

from ..exchange.meshes import write_glb
from ..meshes import vertex_normals
from ..shape import MAX_STRENGTH

CLAY = np.array([0.80, 0.74, 0.68])  # base colour: a warm grey, as sculpting clay
LIGHT = np.array([-0.45, 0.35, 0.82]) / np.linalg.norm([-0.45, 0.35, 0.82])  # from up, left, behind
AXES = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
MARKER_AT, MARKER_LENGTH, MARKER_WIDTH = (-1.25, -1.25, 0.0), 0.45, 0.035  # brush radii
BACKGROUND = (0.16, 0.17, 0.19, 1.0)  # the viewers' clear colour: dark, so the clay stands out


def clay_colors(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) colours of the mesh lit by one light and a little ambient (Lambert, half-wrapped so
    the side away from the light keeps its shape)."""
    lit = (vertex_normals(np.asarray(vertices), faces) @ LIGHT + 0.3) / 1.3
    return np.clip(0.22 + 0.78 * np.clip(lit, 0, 1), 0, 1)[:, None] * CLAY


def box(low, high) -> tuple[np.ndarray, np.ndarray]:
    """The 8 corners and 12 triangles of the axis-aligned box from ``low`` to ``high``."""
    corners = np.array([[(low, high)[(k >> axis) & 1][axis] for axis in range(3)] for k in range(8)], np.float32)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    faces = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    return corners, np.array(faces, np.int64)


def axis_marker() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, colours) of three bars from MARKER_AT along +X, +Y and +Z."""
    parts, start = [], np.array(MARKER_AT)
    for axis in AXES:
        end = start + MARKER_LENGTH * np.array(axis)
        low, high = np.minimum(start, end) - MARKER_WIDTH, np.maximum(start, end) + MARKER_WIDTH
        vertices, faces = box(low, high)
        parts.append((vertices, faces, np.tile(np.array(axis, np.float64) * 0.85 + 0.1, (8, 1))))
    return combine(parts)


def combine(parts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One (vertices, faces, colours) of several, faces renumbered."""
    offsets = np.cumsum([0] + [len(vertices) for vertices, _, _ in parts])
    return (np.concatenate([vertices for vertices, _, _ in parts]).astype(np.float32),
            np.concatenate([faces + offset for (_, faces, _), offset in zip(parts, offsets, strict=False)]),
            np.concatenate([colors for _, _, colors in parts]))


def write_view(path, vertices: np.ndarray, faces: np.ndarray):
    """The GLB of the brush mesh (vertices, faces) in clay with the axis marker."""
    return write_glb(path, *combine([(vertices, faces, clay_colors(vertices, faces)), axis_marker()]))


def height_picture(height: np.ndarray) -> str:
    """A PNG data URL of ``height`` (brush radii) grey as the shape canvas draws its strokes."""
    import base64
    import io

    from PIL import Image

    grey = (255 * np.sqrt(np.clip(height / MAX_STRENGTH, 0, 1))).round().astype(np.uint8)
    png = io.BytesIO()
    Image.fromarray(grey).save(png, format="PNG")
    return "data:image/png;base64," + base64.b64encode(png.getvalue()).decode()


def snapshots_html(snapshots) -> str:
    """The snapshots (PNG path, caption; latest first) as the page shows them: the latest whole at
    the column's width, the earlier ones a click away."""
    def figure(path, caption):
        iteration = int(caption.split("_")[-1])
        return (f"<figure><img src='/gradio_api/file={path}' alt='snapshot at iteration {iteration}'>"
                f"<figcaption>iteration {iteration}</figcaption></figure>")

    if not snapshots:
        return "<p>No snapshot yet.</p>"
    latest, earlier = snapshots[0], snapshots[1:]
    more = (f"<details><summary>{len(earlier)} earlier</summary>{''.join(figure(*s) for s in earlier)}</details>"
            if earlier else "")
    return figure(*latest) + more
