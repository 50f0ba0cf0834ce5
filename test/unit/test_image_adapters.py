"""msg_adapters.image and msg_adapters.camera_info: pure field conversions, no ROS graph."""
import array

import numpy as np
import pytest

from msg_adapters.camera_info import camera_info_parts, intrinsics_from_msg, intrinsics_from_parts
from msg_adapters.image import ENCODINGS, image_from_msg, pack_image, unpack_image


def _array(encoding, h=5, w=7, seed=0):
    kind, ch = ENCODINGS[encoding]
    rng = np.random.default_rng(seed)
    hi = 65535 if kind == "u2" else 255
    return rng.integers(0, hi + 1, (h, w) + ((ch,) if ch > 1 else ())).astype(kind)


@pytest.mark.parametrize("encoding", list(ENCODINGS))
def test_round_trip_every_encoding(encoding):
    a = _array(encoding)
    p = pack_image(a, encoding)
    assert p["step"] == a.shape[1] * a.itemsize * (a.shape[2] if a.ndim == 3 else 1)
    b = unpack_image(p["height"], p["width"], p["encoding"], p["step"], p["data"], p["is_bigendian"])
    assert b.dtype == a.dtype and np.array_equal(a, b)


def test_padded_rows_and_big_endian_mono16():
    a = _array("mono16", 4, 3)
    rows = [a[r].astype(">u2").tobytes() + b"\xee" * 5 for r in range(4)]  # 6 bytes + 5 padding
    b = unpack_image(4, 3, "mono16", 11, b"".join(rows), is_bigendian=True)
    assert np.array_equal(a, b) and b.dtype.isnative
    little = unpack_image(4, 3, "mono16", 6, a.astype("<u2").tobytes(), is_bigendian=False)
    assert np.array_equal(a, little)
    # the same bytes read with the wrong endianness are byte-swapped: endianness is honoured
    swapped = unpack_image(4, 3, "mono16", 6, a.astype("<u2").tobytes(), is_bigendian=True)
    assert np.array_equal(swapped, a.byteswap())


def test_rgb_and_bgr_keep_channel_order():
    a = np.zeros((2, 2, 3), np.uint8)
    a[..., 0] = 10
    a[..., 2] = 200
    for enc in ("rgb8", "bgr8"):
        p = pack_image(a, enc)
        assert np.array_equal(unpack_image(2, 2, enc, p["step"], p["data"]), a)


def test_rclpy_and_numpy_buffers():
    a = _array("mono8")
    p = pack_image(a, "mono8")
    for data in (array.array("B", p["data"]), np.frombuffer(p["data"], np.uint8), bytearray(p["data"])):
        assert np.array_equal(unpack_image(5, 7, "mono8", 7, data), a)

    class Msg:  # duck-typed message (rclpy and rosbags share the field names)
        height, width, encoding, step, is_bigendian = 5, 7, "mono8", 7, 0
        data = array.array("B", p["data"])
    assert np.array_equal(image_from_msg(Msg), a)


@pytest.mark.parametrize("args, reason", [
    ((4, 4, "yuv422", 8, bytes(32)), "unsupported encoding 'yuv422'"),
    ((4, 4, "bayer_rggb8", 4, bytes(16)), "unsupported encoding"),
    ((4, 4, "rgb8", 8, bytes(32)), "step 8 < width*channels*bytes = 12"),
    ((4, 4, "mono8", 4, bytes(15)), "data has 15 bytes, expected step*height = 16"),
    ((4, 4, "mono16", 8, bytes(40)), "data has 40 bytes, expected step*height = 32"),
    ((0, 4, "mono8", 4, b""), "bad image size"),
])
def test_bad_images_raise_with_reason(args, reason):
    with pytest.raises(ValueError, match=reason.replace("*", r"\*")):
        unpack_image(*args)


def test_pack_rejects_mismatched_arrays():
    with pytest.raises(ValueError, match="does not fit rgb8"):
        pack_image(np.zeros((4, 4), np.uint8), "rgb8")
    with pytest.raises(ValueError, match="dtype uint8 does not fit mono16"):
        pack_image(np.zeros((4, 4), np.uint8), "mono16")
    with pytest.raises(ValueError, match="unsupported encoding"):
        pack_image(np.zeros((4, 4), np.uint8), "jpeg")


# ------------------------------------------------------------------------------------ camera_info
K = np.array([[500.0, 0, 320], [0, 505.0, 240], [0, 0, 1]])


@pytest.mark.parametrize("model, n", [("plumb_bob", 5), ("plumb_bob", 4), ("rational_polynomial", 8),
                                      ("equidistant", 4)])
def test_camera_info_round_trip(model, n):
    D = np.arange(1, n + 1) * 0.01
    p = camera_info_parts(K, D, model, 640, 480)
    got = intrinsics_from_parts(p["width"], p["height"], p["distortion_model"], p["d"], p["k"])
    assert np.array_equal(got.K, K) and np.array_equal(got.D, D) and got.model == model
    assert (got.width, got.height) == (640, 480)
    assert np.array_equal(np.asarray(p["p"]).reshape(3, 4)[:, :3], K)


def test_camera_info_ros1_field_names():
    class Ros1Info:
        width, height, distortion_model = 640, 480, "plumb_bob"
        D, K = [0.1, 0, 0, 0, 0], K.ravel().tolist()
    assert intrinsics_from_msg(Ros1Info).D[0] == 0.1


def test_empty_model_and_d_is_pinhole():
    got = intrinsics_from_parts(640, 480, "", [], K.ravel())
    assert got.model == "plumb_bob" and np.array_equal(got.D, np.zeros(5))


@pytest.mark.parametrize("kw, reason", [
    ({"k": np.zeros(9)}, "K is all zeros"),
    ({"model": "kannala_brandt"}, "unknown distortion model 'kannala_brandt'"),
    ({"model": "", "d": [0.1] * 5}, "unknown distortion model ''"),
    ({"d": [0.1] * 3}, "plumb_bob needs 4 or 5 coefficients in D, got 3"),
    ({"model": "equidistant", "d": [0.1] * 5}, "equidistant needs 4 coefficients"),
    ({"width": 0}, "image size 0x480 is empty"),
    ({"k": [1.0] * 8}, "K must be 9 finite numbers"),
    ({"k": [-500.0, 0, 320, 0, 500, 240, 0, 0, 1]}, "non-positive focal length"),
    ({"k": [500.0, 0, 320, 0, 500, 240, 0, 0, 0]}, "not an upper-triangular camera matrix"),
    ({"d": [np.nan] * 5}, "non-finite"),
])
def test_bad_camera_info_raises_with_reason(kw, reason):
    args = {"width": 640, "height": 480, "model": "plumb_bob", "d": [0.0] * 5, "k": K.ravel(), **kw}
    with pytest.raises(ValueError, match=reason):
        intrinsics_from_parts(args["width"], args["height"], args["model"], args["d"], args["k"])
