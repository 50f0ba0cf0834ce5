"""Synthetic camera images with exact ground truth (no downloads): textured planes ray-cast through
a distorted camera along the trajectory of relpose_ros.data.trajectories.

Scene: a textured room (floor, ceiling, side walls, far wall) around the walk along +z, random
boxes and free-standing tilted planes at known depths in front of it. Textures are multi-octave
value noise with blobs (band-limited: no feature smaller than a few texels, 1 cm texels). Each pixel
centre's ray comes from the camera model's own undistortion (CameraModel.bearings), so the images
follow the distortion model exactly; every pixel takes the texture of its nearest hit (bilinear).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from relpose_ros.data.trajectories import trajectory
from relpose_ros.frontend.camera import CameraModel

TEXEL_M = 0.01  # texture resolution (m per texel)


def default_camera(model: str = "plumb_bob") -> CameraModel:
    """640x480, f = 500 px, with noticeable distortion of the given model."""
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    D = {"plumb_bob": [-0.18, 0.04, 0.0008, -0.0005, 0.0],
         "rational_polynomial": [-0.15, 0.03, 0.0008, -0.0005, 0.0, 0.02, -0.01, 0.005],
         "equidistant": [0.05, -0.01, 0.004, -0.001]}[model]
    return CameraModel(K, np.array(D), model, 640, 480)


@dataclass(frozen=True, eq=False)
class Plane:
    """Rectangle origin + a u + b v, (a, b) in [0, 1]^2 (u, v orthogonal), with its texture."""

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    texture: np.ndarray  # (rows along v, cols along u) uint8


def noise_texture(rng, cols: int, rows: int) -> np.ndarray:
    """uint8 texture: value noise at periods 4..64 texels plus random dark/bright discs."""
    acc = np.zeros((rows, cols), np.float32)
    for period, amp in ((4, 0.6), (8, 0.9), (16, 1.0), (32, 0.8), (64, 0.6)):
        small = rng.standard_normal((rows // period + 2, cols // period + 2)).astype(np.float32)
        acc += amp * cv2.resize(small, (cols + 2 * period, rows + 2 * period),
                                interpolation=cv2.INTER_CUBIC)[period:period + rows, period:period + cols]
    img = 128 + 38 * acc / acc.std()
    for _ in range(max(1, cols * rows // 4000)):
        c = (int(rng.integers(cols)), int(rng.integers(rows)))
        cv2.circle(img, c, int(rng.integers(3, 12)), float(rng.choice([30, 225])), -1, cv2.LINE_AA)
    return np.clip(cv2.GaussianBlur(img, (0, 0), 1.0), 0, 255).astype(np.uint8)


def _plane(rng, origin, u, v) -> Plane:
    u, v = np.asarray(u, float), np.asarray(v, float)
    cols, rows = (max(8, int(np.linalg.norm(a) / TEXEL_M)) for a in (u, v))
    return Plane(np.asarray(origin, float), u, v, noise_texture(rng, cols, rows))


def _box(rng, centre, size, yaw) -> list[Plane]:
    """The 4 vertical faces and the top of a box standing on its bottom face (y down)."""
    c, s = np.cos(yaw), np.sin(yaw)
    ex = np.array([c, 0, -s]) * size[0]
    ez = np.array([s, 0, c]) * size[2]
    ey = np.array([0, -size[1], 0.0])  # up
    b = np.asarray(centre, float) - ex / 2 - ez / 2  # bottom corner
    faces = [(b, ex, ey), (b + ez, ex, ey), (b, ez, ey), (b + ex, ez, ey), (b + ey, ex, ez)]
    return [_plane(rng, o, u, v) for o, u, v in faces]


def random_scene(seed: int = 0, length: float = 16.0, num_boxes: int = 6, num_planes: int = 4) -> list[Plane]:
    """Room 8 m wide, 4 m tall (floor at y = 1.5 m), length m deep from z = -1, plus random objects
    at depths 6-13 m (beyond the walk of trajectory(21) at 5 Hz, which ends near z = 4 m)."""
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1, z0, z1 = -4.0, 4.0, -2.5, 1.5, -1.0, -1.0 + length
    scene = [
        _plane(rng, [x0, y0, z1], [x1 - x0, 0, 0], [0, y1 - y0, 0]),  # far wall
        _plane(rng, [x0, y1, z0], [x1 - x0, 0, 0], [0, 0, length]),  # floor
        _plane(rng, [x0, y0, z0], [x1 - x0, 0, 0], [0, 0, length]),  # ceiling
        _plane(rng, [x0, y0, z0], [0, 0, length], [0, y1 - y0, 0]),  # left wall
        _plane(rng, [x1, y0, z0], [0, 0, length], [0, y1 - y0, 0]),  # right wall
    ]
    for _ in range(num_boxes):
        size = rng.uniform([0.5, 0.4, 0.5], [1.4, 1.6, 1.4])
        centre = [rng.uniform(-3.0, 3.0), y1, rng.uniform(6.0, 13.0)]
        scene += _box(rng, centre, size, rng.uniform(-0.6, 0.6))
    for _ in range(num_planes):
        w, h = rng.uniform(0.8, 2.0, 2)
        yaw, pitch = rng.uniform(-0.7, 0.7), rng.uniform(-0.3, 0.3)
        u = np.array([np.cos(yaw), 0, -np.sin(yaw)]) * w
        v = np.array([np.sin(yaw) * np.sin(pitch), np.cos(pitch), np.cos(yaw) * np.sin(pitch)]) * h
        centre = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-1.5, 0.5), rng.uniform(6.0, 13.0)])
        scene.append(_plane(rng, centre - u / 2 - v / 2, u, v))
    return scene


class Renderer:
    """Ray caster of a scene for one camera (the per-pixel rays are computed once)."""

    def __init__(self, scene: list[Plane], camera: CameraModel):
        self.scene, self.camera = scene, camera
        w, h = camera.width, camera.height
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        rays = camera.bearings(np.stack([u.ravel(), v.ravel()], axis=1))  # (h w, 3)
        self.rays = [np.ascontiguousarray(rays[:, i], dtype=np.float32) for i in range(3)]
        self._textures = [pl.texture.astype(np.float32) for pl in scene]

    def render(self, R_wc: np.ndarray, c_w: np.ndarray, noise_std: float = 0.0, rng=None) -> np.ndarray:
        """uint8 (H, W) image of the camera at R_wc, c_w (camera-to-world); background 0."""
        h, w = self.camera.height, self.camera.width
        R, c_w = np.asarray(R_wc, np.float32), np.asarray(c_w, float)
        d = [R[i, 0] * self.rays[0] + R[i, 1] * self.rays[1] + R[i, 2] * self.rays[2] for i in range(3)]
        best = np.full(w * h, np.inf, np.float32)
        out = np.zeros(w * h, np.float32)
        near_first = np.argsort([np.linalg.norm(pl.origin + (pl.u + pl.v) / 2 - c_w) for pl in self.scene])
        for k in near_first:
            pl, tex = self.scene[k], self._textures[k]
            n = np.cross(pl.u, pl.v).astype(np.float32)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.float32((pl.origin - c_w) @ n) / (n[0] * d[0] + n[1] * d[1] + n[2] * d[2])
            idx = np.flatnonzero((s > 1e-6) & (s < best))
            si = s[idx]
            hit = [np.float32(c_w[i] - pl.origin[i]) + si * d[i][idx] for i in range(3)]
            uu, vv = (np.asarray(a / (a @ a), np.float32) for a in (pl.u, pl.v))
            a = uu[0] * hit[0] + uu[1] * hit[1] + uu[2] * hit[2]
            b = vv[0] * hit[0] + vv[1] * hit[1] + vv[2] * hit[2]
            ok = (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
            idx = idx[ok]
            rows, cols = tex.shape
            out[idx] = _bilinear(tex, a[ok] * (cols - 1), b[ok] * (rows - 1))
            best[idx] = si[ok]
        if noise_std > 0:
            out += (rng or np.random.default_rng(0)).normal(0.0, noise_std, out.shape).astype(np.float32)
        return np.clip(out + 0.5, 0, 255).astype(np.uint8).reshape(h, w)


def _bilinear(tex: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of a float texture at (x, y) (column, row), inside the texture."""
    x0 = np.clip(x.astype(np.int32), 0, tex.shape[1] - 2)
    y0 = np.clip(y.astype(np.int32), 0, tex.shape[0] - 2)
    fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
    t = tex
    top = t[y0, x0] * (1 - fx) + t[y0, x0 + 1] * fx
    bottom = t[y0 + 1, x0] * (1 - fx) + t[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


class RenderedFrame(NamedTuple):
    stamp_ns: int
    image: np.ndarray  # (H, W) uint8
    T_wc: np.ndarray  # (4, 4) camera-to-world, exact


def render_sequence(num_frames: int = 21, camera: CameraModel | None = None, rate_hz: float = 5.0,
                    seed: int = 0, noise_std: float = 1.0, start_ns: int = 1_700_000_000 * 10**9):
    """Frames along trajectory(num_frames, rate_hz) (the one relpose_synth_bag uses), stamped
    start_ns + k / rate_hz, with the exact camera-to-world poses."""
    camera = camera or default_camera()
    renderer = Renderer(random_scene(seed), camera)
    rng = np.random.default_rng(seed + 1)
    Rw, cw = trajectory(num_frames, rate_hz)
    out = []
    for k in range(num_frames):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rw[k], cw[k]
        out.append(RenderedFrame(start_ns + int(round(k * 1e9 / rate_hz)),
                                 renderer.render(Rw[k], cw[k], noise_std, rng), T))
    return out


def write_synthetic_image_bag(path, num_frames: int = 21, camera: CameraModel | None = None,
                              encoding: str = "rgb8", gt_kind: str = "pose", seed: int = 0, **kw):
    """render_sequence() written as an image bag (image_bags.write_image_bag); returns the frames."""
    from relpose_ros.data.image_bags import ImageRecord, write_image_bag

    camera = camera or default_camera()
    frames = render_sequence(num_frames, camera, seed=seed)
    records = [ImageRecord(f.stamp_ns, encode_gray(f.image, encoding), encoding) for f in frames]
    write_image_bag(path, records, (camera.K, camera.D, camera.model, camera.width, camera.height),
                    [(f.stamp_ns, f.T_wc) for f in frames], gt_kind=gt_kind, **kw)
    return frames


def encode_gray(gray: np.ndarray, encoding: str) -> np.ndarray:
    """A gray uint8 image as the array an encoding holds (colour: equal channels; mono16: x 257)."""
    if encoding in ("mono8", "8UC1"):
        return gray
    if encoding in ("mono16", "16UC1"):
        return gray.astype(np.uint16) * 257
    channels = {"rgb8": 3, "bgr8": 3, "8UC3": 3, "rgba8": 4, "bgra8": 4}[encoding]
    out = np.repeat(gray[:, :, None], channels, axis=2)
    if channels == 4:
        out[:, :, 3] = 255
    return out
