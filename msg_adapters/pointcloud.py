"""PointCloud2 byte layout of the `matches` topic, as pure numpy (no message classes).

One point per correspondence, fields b1x b1y b1z (bearing in camera 1) b2x b2y b2z (camera 2),
FLOAT64 or FLOAT32, optional `weight`, optional `focal_px` (the same value at every point: pixels
per unit normalized coordinate of the camera that made the matches, for pixel thresholds). Works
for rclpy and rosbags messages alike: callers pass the message's fields as (name, offset, datatype,
count) tuples.
"""
from __future__ import annotations

import numpy as np

# sensor_msgs/msg/PointField datatypes
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
_NUMPY = {INT8: "i1", UINT8: "u1", INT16: "i2", UINT16: "u2", INT32: "i4", UINT32: "u4",
          FLOAT32: "f4", FLOAT64: "f8"}
BEARING_FIELDS = ("b1x", "b1y", "b1z", "b2x", "b2y", "b2z")
WEIGHT_FIELD = "weight"
FOCAL_FIELD = "focal_px"


def pack_matches(f1, f2, weights=None, datatype: int = FLOAT64, focal_px: float | None = None) -> dict:
    """Arrays -> dict(fields, point_step, row_step, width, height, is_bigendian, data: bytes).

    Fields: BEARING_FIELDS, then WEIGHT_FIELD if weights, then FOCAL_FIELD if focal_px.
    """
    f1 = np.asarray(f1, dtype=float).reshape(-1, 3)
    f2 = np.asarray(f2, dtype=float).reshape(-1, 3)
    if f1.shape != f2.shape:
        raise ValueError(f"f1 and f2 shapes differ: {f1.shape} vs {f2.shape}")
    if datatype not in (FLOAT32, FLOAT64):
        raise ValueError("datatype must be FLOAT32 or FLOAT64")
    names = (list(BEARING_FIELDS) + ([WEIGHT_FIELD] if weights is not None else [])
             + ([FOCAL_FIELD] if focal_px is not None else []))
    size = 4 if datatype == FLOAT32 else 8
    dt = np.dtype({"names": names, "formats": ["<" + _NUMPY[datatype]] * len(names),
                   "offsets": [i * size for i in range(len(names))], "itemsize": size * len(names)})
    arr = np.zeros(f1.shape[0], dtype=dt)
    for i, name in enumerate(BEARING_FIELDS):
        arr[name] = (f1 if i < 3 else f2)[:, i % 3]
    if weights is not None:
        arr[WEIGHT_FIELD] = np.asarray(weights, dtype=float).reshape(-1)
    if focal_px is not None:
        arr[FOCAL_FIELD] = float(focal_px)
    return {"fields": [(n, i * size, datatype, 1) for i, n in enumerate(names)],
            "point_step": dt.itemsize, "row_step": dt.itemsize * f1.shape[0], "width": f1.shape[0],
            "height": 1, "is_bigendian": False, "data": arr.tobytes()}


def unpack_matches(fields, point_step: int, row_step: int, width: int, height: int, data,
                   is_bigendian: bool = False):
    """PointCloud2 parts -> (f1, f2, weights or None); ValueError with the reason when malformed.

    fields: iterable of (name, offset, datatype, count). Honours point_step, row_step, offsets,
    datatypes and endianness; rows are read with row_step so padded rows work too.
    """
    fields = list(fields)
    names_all = [f[0] for f in fields]
    dup = sorted({n for n in names_all if names_all.count(n) > 1})
    if dup:
        raise ValueError(f"duplicate field names {dup}")
    fmap = {name: (off, dtype, count) for name, off, dtype, count in fields}
    missing = [n for n in BEARING_FIELDS if n not in fmap]
    if missing:
        raise ValueError(f"missing fields {missing}")
    if height < 1 or width < 0:
        raise ValueError(f"bad cloud size height={height} width={width}")
    buf = bytes(data)
    if point_step <= 0 or row_step < point_step * width:
        raise ValueError(f"bad point_step/row_step ({point_step}, {row_step}) for width {width}")
    if len(buf) < row_step * (height - 1) + point_step * width:
        raise ValueError(f"data has {len(buf)} bytes, expected {row_step * height}")
    order = ">" if is_bigendian else "<"
    names = [n for n in list(BEARING_FIELDS) + [WEIGHT_FIELD] if n in fmap]
    formats, offsets = [], []
    for n in names:
        off, dtype, count = fmap[n]
        if dtype not in _NUMPY:
            raise ValueError(f"field {n} has unknown datatype {dtype}")
        if count != 1:
            raise ValueError(f"field {n} has count {count}, expected 1")
        if off < 0 or off + np.dtype(_NUMPY[dtype]).itemsize > point_step:
            raise ValueError(f"field {n} at offset {off} does not fit point_step {point_step}")
        formats.append(order + _NUMPY[dtype])
        offsets.append(off)
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    rows = [np.frombuffer(buf, dtype=dt, count=width, offset=r * row_step) for r in range(height)]
    arr = np.concatenate(rows)
    f1, f2 = _bearings(arr)
    if not _plausible(f1, f2) and _plausible(*_bearings(arr.view(arr.dtype.newbyteorder()))):
        said, real = ("big", "little") if is_bigendian else ("little", "big")
        raise ValueError(f"is_bigendian={bool(is_bigendian)} but the bearings decode as {real}-endian "
                         f"numbers: the data is not {said}-endian (wrong is_bigendian flag)")
    w = arr[WEIGHT_FIELD].astype(float) if WEIGHT_FIELD in fmap else None
    return f1, f2, w


def unpack_focal_px(fields, point_step: int, width: int, data, is_bigendian: bool = False) -> float | None:
    """The FOCAL_FIELD value of the first point, None without that field or points; ValueError if malformed."""
    fmap = {name: (off, dtype) for name, off, dtype, _ in fields}
    if FOCAL_FIELD not in fmap or width < 1:
        return None
    off, dtype = fmap[FOCAL_FIELD]
    if dtype not in (FLOAT32, FLOAT64):
        raise ValueError(f"field {FOCAL_FIELD} has datatype {dtype}, expected FLOAT32 or FLOAT64")
    dt = np.dtype(_NUMPY[dtype]).newbyteorder(">" if is_bigendian else "<")
    buf = bytes(data)
    if off < 0 or off + dt.itemsize > min(point_step, len(buf)):
        raise ValueError(f"field {FOCAL_FIELD} at offset {off} does not fit the data")
    return float(np.frombuffer(buf, dtype=dt, count=1, offset=off)[0])


def _bearings(arr):
    with np.errstate(all="ignore"):  # garbage bytes may not fit a float64 cast quietly
        f1 = np.stack([arr[n].astype(float) for n in BEARING_FIELDS[:3]], axis=1)
        f2 = np.stack([arr[n].astype(float) for n in BEARING_FIELDS[3:]], axis=1)
    return f1, f2


def _plausible(f1, f2) -> bool:
    """Most rows finite with norms in [1e-6, 1e6]: what bearings of any sane scaling look like.

    Bytes read with the wrong byte order give exponents from the mantissa bytes: NaN/inf, denormals
    and norms spread over hundreds of decades."""
    if len(f1) == 0:
        return True
    with np.errstate(all="ignore"):
        n = np.concatenate([np.linalg.norm(f1, axis=1), np.linalg.norm(f2, axis=1)])
    return np.mean((n >= 1e-6) & (n <= 1e6)) >= 0.9
