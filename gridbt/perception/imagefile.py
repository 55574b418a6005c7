"""Reading a frame from a file for `gridbt vision`: BMP/JPEG/PNG, every fault one line."""

from __future__ import annotations

import cv2
import numpy as np

from gridbt.errors import InputError
from gridbt.perception.detector import check_image


def _truncation(data: bytes) -> str | None:
    """Why an encoded BMP/JPEG/PNG is incomplete, or None when it looks whole."""
    if data[:2] == b"BM":
        if len(data) < 54:
            return "BMP header is truncated"
        offset = int.from_bytes(data[10:14], "little")
        width = int.from_bytes(data[18:22], "little", signed=True)
        height = int.from_bytes(data[22:26], "little", signed=True)
        bits = int.from_bytes(data[28:30], "little")
        compression = int.from_bytes(data[30:34], "little")
        if compression == 0 and width > 0 and bits in (1, 4, 8, 16, 24, 32):
            stride = ((width * bits + 31) // 32) * 4
            need = offset + stride * abs(height)
            if len(data) < need:
                return f"BMP pixel data is truncated ({len(data)} of {need} bytes)"
    elif data[:2] == b"\xff\xd8":
        if b"\xff\xd9" not in data[-64:]:
            return "JPEG data is truncated (no end-of-image marker)"
    elif data[:8] == b"\x89PNG\r\n\x1a\n":
        if b"IEND" not in data[-16:]:
            return "PNG data is truncated (no IEND chunk)"
    else:
        return "not a BMP, JPEG or PNG file"
    return None


def _decode_quietly(data: np.ndarray) -> tuple[np.ndarray | None, str]:
    """cv2.imdecode with the C library's warnings on fd 2 captured instead of printed."""
    import os
    import tempfile

    with tempfile.TemporaryFile() as tmp:
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        noise = tmp.read().decode("utf-8", "replace").strip()
    return img, noise


#: Largest image file `load_image` reads, bytes (a 4K BMP is 25 MB).
MAX_IMAGE_BYTES = 64 << 20


def load_image(path: str) -> np.ndarray:
    """Read a BMP/JPEG/PNG frame as HxWx3 uint8 BGR; anything else is a one-line InputError.
    The file goes through the one input gate (a regular file of at most MAX_IMAGE_BYTES:
    a FIFO or /dev/zero is refused, not read forever)."""
    from pathlib import Path

    from gridbt.config.yamlfile import read_bytes

    p = Path(path)
    data = read_bytes(p, "an image file", MAX_IMAGE_BYTES)
    if not data:
        raise InputError(f"{p}: empty file")
    why = _truncation(data)
    if why:
        raise InputError(f"{p}: {why}")
    img, noise = _decode_quietly(np.frombuffer(data, np.uint8))
    if img is None:
        raise InputError(f"{p}: cannot decode the image (corrupt data)")
    if "corrupt" in noise.lower() or "premature" in noise.lower():
        raise InputError(f"{p}: corrupt image data ({noise.splitlines()[0]})")
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] != 3):
        n = 1 if img.ndim == 2 else img.shape[2]
        raise InputError(f"{p}: has {n} channel(s); expected a colour image with 3 (BGR)")
    if img.dtype != np.uint8:
        raise InputError(f"{p}: {img.dtype} pixels; expected 8 bits per channel")
    try:
        return check_image(img)
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None
