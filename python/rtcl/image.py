"""Images as rt writes them: 8-bit conversion, sRGB for display, and files
written by librt's own writer, so a saved image is byte-identical to the rt
binary's for every format (.png .bmp .ppm .pfm)."""
from __future__ import annotations

import ctypes
import os
import tempfile
from typing import TYPE_CHECKING, Any, Union

import numpy as np

from ._lib import lib

if TYPE_CHECKING:
    from .session import RenderStats

PathLike = Union[str, "os.PathLike[str]"]
FORMATS = (".png", ".bmp", ".ppm", ".pfm")


def to_8bit(img: Any) -> np.ndarray:
    """8-bit values exactly as every 8-bit writer of rt (host/image/write.c rt_to_8bit):
    0 for zero, negative and NaN, 255 from 1 up, else floor(E * 255 + 0.5) computed in
    double (float32 arithmetic would round some values one level differently)."""
    v = np.asarray(img, dtype=np.float32).astype(np.float64)
    out = np.floor(np.where(v > 0, v, 0.0) * 255.0 + 0.5)
    out = np.where(v >= 1.0, 255.0, out)
    return np.where(v > 0, out, 0.0).astype(np.uint8)


def srgb(img: Any) -> np.ndarray:
    """Linear radiance to sRGB-encoded values in [0, 1] (IEC 61966-2-1), for display.
    rt's own files hold the linear values (no gamma), as the original ray tracer did."""
    v = np.clip(np.nan_to_num(np.asarray(img, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055).astype(np.float32)


def image_format_ok(path: PathLike) -> bool:
    """Whether rt can write `path` (.bmp .ppm .png .pfm, any case)."""
    return lib.rt_image_format_from_path(os.fsencode(os.fspath(path))) >= 0


def save(path: PathLike, img: Any) -> None:
    """Writes (H, W, 3) linear radiance as rt does: the format by extension (.png .bmp
    .ppm .pfm), written to a temporary file and renamed (librt's writer, so the bytes
    are the rt binary's). ``ValueError`` for another extension or shape, ``OSError``
    when the file cannot be written."""
    path = os.fspath(path)
    if not image_format_ok(path):
        raise ValueError(f"unsupported image type '{path}' (use {', '.join(FORMATS)})")
    a = np.ascontiguousarray(img, dtype=np.float32)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"an image is (height, width, 3), not {a.shape}")
    h, w, _ = a.shape
    err = ctypes.create_string_buffer(1024)
    if lib.rt_image_write(os.fsencode(path), w, h, a.ctypes.data, err, len(err)):
        raise OSError(err.value.decode(errors="replace") or f"cannot write {path}")


def png_bytes(img: Any) -> bytes:
    """The PNG file rt would write for `img`, as bytes."""
    fd, tmp = tempfile.mkstemp(suffix=".png", prefix="rtcl-")
    os.close(fd)
    try:
        save(tmp, img)
        with open(tmp, "rb") as f:
            return f.read()
    finally:
        os.unlink(tmp)


class Render:
    """A rendered image and what the render counted.

    ``image``: (H, W, 3) float32 linear radiance, row 0 on top; ``stats``:
    :class:`rtcl.RenderStats`. ``numpy.asarray(render)`` is the image; a notebook
    shows it (``_repr_png_``, the PNG rt writes)."""

    def __init__(self, image: np.ndarray, stats: "RenderStats"):
        self.image = image
        self.stats = stats

    @property
    def width(self) -> int:
        """Pixels a row."""
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        """Rows."""
        return int(self.image.shape[0])

    def to_8bit(self) -> np.ndarray:
        """(H, W, 3) uint8 as rt's 8-bit files hold them (see :func:`rtcl.to_8bit`)."""
        return to_8bit(self.image)

    def srgb(self) -> np.ndarray:
        """sRGB-encoded values for display (see :func:`rtcl.srgb`)."""
        return srgb(self.image)

    def save(self, path: PathLike) -> None:
        """Writes the image as rt does (see :func:`rtcl.save`)."""
        save(path, self.image)

    def _repr_png_(self) -> bytes:
        return png_bytes(self.image)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        return self.image if dtype is None else self.image.astype(dtype)

    def __iter__(self):  # type: ignore[no-untyped-def]
        """``img, stats = session.render()`` unpacks as a pair."""
        return iter((self.image, self.stats))

    def __repr__(self) -> str:
        return f"<rtcl.Render {self.width}x{self.height}, {self.stats.render_seconds:.3f} s>"
