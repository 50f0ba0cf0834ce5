"""Decoded image arrays (msg_adapters.image) -> the 8-bit single-channel images detectors take."""
from __future__ import annotations

import cv2
import numpy as np

_TO_GRAY = {"rgb8": cv2.COLOR_RGB2GRAY, "bgr8": cv2.COLOR_BGR2GRAY, "8UC3": cv2.COLOR_BGR2GRAY,
            "rgba8": cv2.COLOR_RGBA2GRAY, "bgra8": cv2.COLOR_BGRA2GRAY}


def to_gray8(image: np.ndarray, encoding: str) -> np.ndarray:
    """uint8 (H, W). Colour: OpenCV's luminance; 16-bit: scaled so the image maximum maps to 255."""
    img = np.asarray(image)
    if encoding in _TO_GRAY:
        return cv2.cvtColor(img, _TO_GRAY[encoding])
    if img.ndim != 2:
        raise ValueError(f"{encoding} image must be single-channel, got shape {img.shape}")
    if img.dtype == np.uint8:
        return img
    if img.dtype == np.uint16:
        top = int(img.max())
        return (img.astype(np.float64) * (255.0 / max(top, 1)) + 0.5).astype(np.uint8)
    raise ValueError(f"cannot convert {img.dtype} ({encoding}) to 8-bit gray")
