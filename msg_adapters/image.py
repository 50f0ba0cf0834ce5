"""sensor_msgs/Image <-> numpy, as pure functions of the message's fields (no cv_bridge).

Works for rclpy and rosbags messages alike: image_from_msg() reads height, width, encoding,
is_bigendian, step and data; pack_image() returns those fields as a dict for either message class.
Rows are read with `step` (padded rows work), multi-byte pixels with the message's endianness.
"""
from __future__ import annotations

import numpy as np

# encoding: (numpy dtype of one channel, channels). The channel order is the encoding's.
ENCODINGS = {
    "mono8": ("u1", 1), "8UC1": ("u1", 1),
    "mono16": ("u2", 1), "16UC1": ("u2", 1),
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "8UC3": ("u1", 3),
    "rgba8": ("u1", 4), "bgra8": ("u1", 4),
}


def unpack_image(height: int, width: int, encoding: str, step: int, data, is_bigendian: bool = False):
    """Image fields -> array (height, width) or (height, width, channels); ValueError with the reason.

    The array is native-endian and does not share memory with data. data must hold exactly
    step * height bytes and step must fit a row (width * channels * bytes per channel).
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported encoding {encoding!r}; expected one of {', '.join(ENCODINGS)}")
    kind, channels = ENCODINGS[encoding]
    height, width, step = int(height), int(width), int(step)
    if height <= 0 or width <= 0:
        raise ValueError(f"bad image size {width}x{height}")
    itemsize = np.dtype(kind).itemsize
    row = width * channels * itemsize
    if step < row:
        raise ValueError(f"step {step} < width*channels*bytes = {row} for {encoding} {width}x{height}")
    buf = _buffer(data)
    if len(buf) != step * height:
        raise ValueError(f"data has {len(buf)} bytes, expected step*height = {step * height}")
    dt = np.dtype(kind).newbyteorder(">" if is_bigendian else "<")
    rows = np.lib.stride_tricks.as_strided(np.frombuffer(buf, np.uint8), (height, row), (step, 1))
    arr = np.ascontiguousarray(rows).view(dt).reshape(height, width, channels).astype(kind)
    return arr[:, :, 0] if channels == 1 else arr


def image_from_msg(msg):
    """A sensor_msgs/Image (rclpy or rosbags) -> array, see unpack_image."""
    return unpack_image(msg.height, msg.width, msg.encoding, msg.step, msg.data, bool(msg.is_bigendian))


def pack_image(array, encoding: str) -> dict:
    """Array (H, W) or (H, W, C) -> dict(height, width, encoding, is_bigendian, step, data: bytes).

    Little-endian, unpadded rows (step = width * channels * bytes per channel).
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported encoding {encoding!r}; expected one of {', '.join(ENCODINGS)}")
    kind, channels = ENCODINGS[encoding]
    arr = np.asarray(array)
    shape = arr.shape[:2] + ((channels,) if channels > 1 else ())
    if arr.ndim not in (2, 3) or arr.shape != shape or (arr.ndim == 3 and channels == 1):
        raise ValueError(f"array of shape {arr.shape} does not fit {encoding} ({channels} channel(s))")
    if arr.dtype != np.dtype(kind):
        raise ValueError(f"array dtype {arr.dtype} does not fit {encoding} ({np.dtype(kind)})")
    height, width = arr.shape[:2]
    data = np.ascontiguousarray(arr, dtype=np.dtype(kind).newbyteorder("<")).tobytes()
    return {"height": height, "width": width, "encoding": encoding, "is_bigendian": False,
            "step": width * channels * np.dtype(kind).itemsize, "data": data}


def _buffer(data) -> memoryview:
    """bytes, bytearray, array.array('B') or a uint8 numpy array as a flat byte view."""
    if isinstance(data, np.ndarray):
        return memoryview(np.ascontiguousarray(data).view(np.uint8).reshape(-1))
    return memoryview(data).cast("B")
