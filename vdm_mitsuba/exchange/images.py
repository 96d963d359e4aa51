"""Image files: VDM EXRs and PNG images, written atomically (exchange.atomic).

Blender's VDM Brush Baker writes square RGB EXRs with ZIP compression, half float by default
and float32 optionally (SPEC section 3); we write float32 by default so nothing is rounded.
"""
import contextlib
import errno
import io
import os
import struct
import sys
import tempfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import InputError, WriteFailed
from ..vdm import check_vdm
from .atomic import atomic_path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_exr(path, vdm: np.ndarray, half: bool = False) -> Path:
    """Writes an (R, R, 3) VDM as an RGB EXR (ZIP compression, float32 or half), atomically."""
    import OpenEXR

    vdm = check_vdm(vdm, str(path))
    pixels = np.ascontiguousarray(vdm.astype(np.float16 if half else np.float32))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"RGB": pixels}) as exr:
            try:
                exr.write(str(tmp))
            except RuntimeError as err:  # OpenEXR's for any failed write: the OS's reason is in its text
                raise WriteFailed.of(path, os_reason(str(err))) from None
    return Path(path)


def os_reason(message: str) -> str:
    """The OS's reason (``strerror``: "No space left on device") a library's error ``message``
    quotes, else the message itself."""
    return next((os.strerror(code) for code in sorted(errno.errorcode) if os.strerror(code) in message), message)


def read_exr(path) -> np.ndarray:
    """Reads an RGB or RGBA EXR (half or float32) as a float32 (R, R, 3) VDM."""
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with quiet_output(), OpenEXR.File(str(path), separate_channels=True) as exr:
            channels = {name: np.array(c.pixels) for name, c in exr.channels().items()}
    except Exception as err:  # OpenEXR raises bare RuntimeErrors for anything unreadable
        raise InputError(f"{path}: expected an OpenEXR image ({err})") from None
    missing = [c for c in "RGB" if c not in channels]
    if missing:
        raise InputError(f"{path}: expected R, G and B channels, found {', '.join(sorted(channels)) or 'none'}")
    vdm = np.stack([channels[c] for c in "RGB"], axis=-1)
    return check_vdm(vdm, str(path))


def read_png(path) -> np.ndarray:
    """An 8- or 16-bit PNG as float32 in [0, 1]: (H, W) for grey, (H, W, C) for colour; row 0 at top.

    Read through VTK (with pyvista), which keeps 16-bit colour (Pillow reduces it to 8 bits);
    its chunks are checked and Pillow decodes it first, since VTK's reader stops the process on
    a PNG that libpng rejects.
    """
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() != ".png":
        raise InputError(f"{path}: expected a .png image")
    problem = png_problem(path.read_bytes())
    if problem is not None:
        raise InputError(f"{path}: expected a readable PNG image ({problem})")
    try:
        with Image.open(path) as decoded:
            decoded.load()
    except (OSError, SyntaxError, ValueError) as err:  # Pillow's words for broken image data
        raise InputError(f"{path}: expected a readable PNG image ({err})") from None
    image = read_vtk(path, "PNG image")
    width, height, _ = image.dimensions
    pixels = image.point_data.active_scalars
    pixels = np.asarray(pixels) if pixels is not None else np.zeros(0, np.float32)
    if pixels.dtype not in (np.uint8, np.uint16) or width * height == 0:
        raise InputError(f"{path}: expected an 8- or 16-bit PNG image")
    scale = float(np.iinfo(pixels.dtype).max)
    pixels = pixels.reshape(height, width, -1)[::-1] / scale  # VTK's row 0 is the bottom
    return (pixels[..., 0] if pixels.shape[2] == 1 else pixels).astype(np.float32)


def png_problem(data: bytes) -> str | None:
    """Why the bytes of a PNG file are not a whole one (libpng, behind VTK's reader, stops the
    process on these), or None: the signature, then chunks (length, type, data, CRC-32) from
    IHDR, its width and height below 2^31, to IEND, each within the file with its checksum."""
    if not data.startswith(PNG_SIGNATURE):
        return "no PNG signature"
    at = len(PNG_SIGNATURE)
    while at + 8 <= len(data):
        length, kind = struct.unpack_from(">I4s", data, at)
        kind = kind.decode("latin-1")
        end = at + 12 + length
        if length >= 2 ** 31 or end > len(data):
            return f"its {kind} chunk runs past the end of the file"
        if zlib.crc32(data[at + 4:end - 4]) != struct.unpack_from(">I", data, end - 4)[0]:
            return f"its {kind} chunk fails its checksum"
        if at == len(PNG_SIGNATURE) and (kind != "IHDR" or length < 8 or
                                         not all(0 < n < 2 ** 31 for n in struct.unpack_from(">II", data, at + 8))):
            return "expected an IHDR chunk with its width and height first"
        if kind == "IEND":
            return None
        at = end
    return "the file ends before its IEND chunk"


@contextlib.contextmanager
def quiet_output():
    """Keeps what a library prints on stdout and stderr during the block off the terminal (a
    reader's own log: the error raised says what went wrong), both what native code writes to
    the file descriptors and what goes through Python's sys.stdout and sys.stderr."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with tempfile.TemporaryFile() as sink, contextlib.redirect_stdout(io.StringIO()), \
                contextlib.redirect_stderr(io.StringIO()):
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
    finally:
        for fd in saved:
            os.close(fd)


def read_vtk(path: Path, what: str):
    """The pyvista dataset VTK's reader for ``path``'s suffix reads, or InputError '{path}: expected
    a readable {what} (why)' in one line: VTK's own reports on a bad file (a log line, a
    multi-line dump of the request) are caught, never printed."""
    import pyvista as pv

    with pv.vtk_verbosity("off"), pv.VtkErrorCatcher(send_to_logging=False) as caught:
        reader = pv.get_reader(str(path))
        failure = pv.Observer(log=False)
        failure.observe(reader.reader)
        try:
            data = reader.read()
        except Exception as err:  # VTK's readers raise assorted errors on malformed files
            raise InputError(f"{path}: expected a readable {what} ({err})") from None
    if (failure.has_event_occurred() or caught.events) and data.n_points == 0:
        why = caught.events[0].alert if caught.events else "the reader failed"
        raise InputError(f"{path}: expected a readable {what} ({why})")
    return data


def write_png(path, image: np.ndarray) -> Path:
    """Writes a float image in [0, 1] ((H, W) or (H, W, 3)) as an 8-bit PNG, atomically."""
    from PIL import Image

    pixels = (np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8)
    with atomic_path(path) as tmp:
        Image.fromarray(pixels).save(tmp, format="PNG")
    return Path(path)
