"""An RGBA image encoded as PNG: the chunks Pillow writes for matplotlib, with a cheaper filter.

Pillow's PNG encoder picks one of the five PNG filters for every row by trying them all (its
adaptive selection, not configurable); on the per-run figures (960x960 RGBA, mostly flat colour)
that choice costs more than the compression itself: 0.033 s a figure at zlib level 1, against
0.014 s for the "Up" filter on every row (one NumPy subtraction) and the same zlib level, for a
file of about the same size. The pixels are the same: PNG is lossless whatever the filter.
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_UP = 2  # PNG filter type "Up": each byte minus the byte above it (the row above row 0 is zeros)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_rgba(rgba, dpi: float, text: dict[str, str] | None = None, level: int = 1) -> bytes:
    """PNG file of an 8-bit RGBA image.

    Parameters
    ----------
    rgba : array_like of uint8, shape (height, width, 4)
        The pixels, top row first.
    dpi : float
        Resolution written in the pHYs chunk (dots per inch), rounded to dots per metre as
        Pillow rounds it.
    text : dict, optional
        tEXt chunks (key: value, both Latin-1), written in this order before the pixel data.
    level : int
        zlib compression level of the pixel data (0-9).

    Returns
    -------
    bytes
        The file: IHDR, tEXt, pHYs, one IDAT, IEND, the order Pillow writes them in.
    """
    img = np.asarray(rgba)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 4 or 0 in img.shape[:2]:
        raise ValueError(f"encode_rgba: give a (height, width, 4) uint8 array, not {img.dtype} "
                         f"of shape {img.shape}")
    h, w = img.shape[:2]
    rows = img.reshape(h, 4 * w)
    raw = np.empty((h, 1 + 4 * w), np.uint8)
    raw[:, 0] = _UP
    raw[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])  # uint8 wraps modulo 256, as the filter does
    out = [_SIGNATURE, _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))]
    for key, value in (text or {}).items():
        out.append(_chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1")))
    ppm = int(dpi / 0.0254 + 0.5)
    out.append(_chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1)))
    out.append(_chunk(b"IDAT", zlib.compress(raw.data, level)))
    out.append(_chunk(b"IEND", b""))
    return b"".join(out)
