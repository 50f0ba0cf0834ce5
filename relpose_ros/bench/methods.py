"""Method adapters: every estimator is called as ``adapter(f1, f2, weights) -> MethodOutput``.

Conventions: f1[i] in camera 1, f2[i] in camera 2, unit rows; (R, t) is camera 2 in
camera 1, X1 = R X2 + s t, |t| = 1. Adapters convert each library's convention to ours.

- ours: every name in relpose_ros.core.METHODS (read at run time), through solve_relative_pose;
  "<method>+ransac" / "<method>+gnc" run core's robust mode first (real data with outliers);
  a trailing "+unrefined" ("auto+ransac+unrefined") publishes the certified optimum (refine=None).
- "opencv" (USAC_ACCURATE: RANSAC + local optimization + final polish on the inliers) and
  "opencv-ransac" (classic RANSAC, no refit): cv2.findEssentialMat (5-point) on normalized image
  points f / f_z with focal 1 and principal point (0, 0), then cv2.recoverPose. OpenCV returns
  x2 = Rc x1 + tc (camera-1 points into camera 2), so camera 2 in camera 1 is R = Rc^T, t = -Rc^T tc.
- nonmin-pose (pip, optional): C2P, C2PFast, EssentialZhao, EssentialGSalguero. Their call is
  model(f0 (3, n), f1 (3, n), w) -> {"R01", "t01", "E01", "is_optimal", ...} with f0^T [t01]x R01 f1 = 0
  and the cheirality X0 = R01 X1 + s t01: the same convention as ours with f0 = our f1.
  Their ``is_optimal`` is a rank test on the SDP solution, not a recomputable bound: it is kept as
  ``self_optimal`` and never counted as a certificate.
- "poselib" (pip, optional; BSD-3): poselib.estimate_relative_pose (LO-RANSAC, MSAC on the Sampson
  error with a cheirality check, truncated-loss local optimization, final Cauchy-loss Sampson
  refinement on the inliers) on normalized image points f / f_z with a PINHOLE camera of focal 1;
  max_epipolar_error = threshold_px / focal_px (context) or the default normalized threshold.
  PoseLib returns x2 = Rp x1 + tp, converted like OpenCV's.
"""
from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np

from relpose_ros import core
from relpose_ros.data.synthetic import FOCAL_PX

OPENCV = "opencv"
POSELIB = "poselib"
NONMIN_MODELS = ("C2P", "C2PFast", "EssentialZhao", "EssentialGSalguero")
MIN_OPENCV_PAIRS = 5


@dataclass(frozen=True)
class MethodOutput:
    """One estimate. R/t None when the method failed (status says why)."""

    R: np.ndarray | None
    t: np.ndarray | None
    status: str
    certified: bool = False  # only from a recomputable lower bound (our methods)
    lower_bound: float | None = None  # a valid lower bound on the global minimum, if any
    self_optimal: bool | None = None  # a peer's own optimality flag (not a certificate)
    time_s: float = float("nan")  # wall time of the call (conversion included)
    n_used: int = 0  # pairs the estimate used (OpenCV / robust: inliers)
    on_subset: bool = False  # solved (and certified) on an inlier subset: not a candidate for f*
    path: str = ""  # the path that produced it (ours: res.method, e.g. auto -> sdp)
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Method:
    name: str
    family: str  # "ours" | "opencv" | "nonmin-pose"
    certifying: bool  # produces certificates (recomputable lower bounds)
    run: Callable[..., MethodOutput]  # run(f1, f2, weights=None, context=None)


# ------------------------------------------------------------------------------------------ ours
ROBUST_MODES = tuple(m for m in core.ROBUST_MODES if m is not None)  # method-name suffixes
UNREFINED = "+unrefined"  # name suffix: solve_relative_pose(..., refine=None)


def _ours(name: str) -> Method:
    """name: a core method, optionally with a robust suffix ("auto+ransac", "sdp+gnc"): then the
    consensus runs first and the certificate refers to the inlier subset (on_subset=True); then
    optionally UNREFINED: the published pose is the certified optimum, not its refinement."""
    base, refine = (name[:-len(UNREFINED)], None) if name.endswith(UNREFINED) else (name, "sampson")
    method, _, robust = base.partition("+") if base.split("+")[-1] in ROBUST_MODES else (base, "", "")
    robust = robust or None

    def run(f1, f2, weights=None, context=None):
        t0 = time.perf_counter()
        res = core.solve_relative_pose(f1, f2, method=method, weights=weights, robust=robust,
                                       refine=refine, **pixel_kwargs(context))
        dt = time.perf_counter() - t0
        used = int(res.num_pairs if res.inliers is None else np.count_nonzero(res.inliers))
        return MethodOutput(res.R, res.t, res.status, certified=bool(res.certified),
                            lower_bound=res.lower_bound, time_s=dt, n_used=used, path=res.method,
                            on_subset=robust is not None,
                            info={"cost": res.cost, "pose_certified": (res.R_certified, res.t_certified),
                                  "inliers": res.inliers})

    return Method(name, "ours", method not in ("8pt", "8pt+eig"), run)


def pixel_kwargs(context: dict | None) -> dict:
    """focal_px / threshold_px for solve_relative_pose from a run context (synthetic settings,
    --focal-px), when core takes them."""
    import inspect

    ctx = context or {}
    params = inspect.signature(core.solve_relative_pose).parameters
    return {k: ctx[k] for k in ("focal_px", "threshold_px") if k in ctx and k in params}


def _is_ours(name: str) -> bool:
    name = name[:-len(UNREFINED)] if name.endswith(UNREFINED) else name
    base, _, robust = name.rpartition("+")
    if robust in ROBUST_MODES and base in core.METHODS:
        return True
    return name in core.METHODS


# ---------------------------------------------------------------------------------------- OpenCV
def opencv_to_ours(Rc: np.ndarray, tc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's (Rc, tc) with x2 = Rc x1 + tc  ->  ours: X1 = R X2 + s t, |t| = 1."""
    R = Rc.T
    t = -(Rc.T @ np.asarray(tc, float).reshape(3))
    n = np.linalg.norm(t)
    return R, (t / n if n > 0 else t)


OPENCV_VARIANTS = {"opencv": "USAC_ACCURATE", "opencv-ransac": "RANSAC"}
SYNTH_FOCAL_PX = FOCAL_PX  # the synthetic generator's focal length


def opencv_threshold(flag: str, context: dict | None, default: float) -> float:
    """Sampson threshold in normalized units (pixels / focal).

    Synthetic (context has sigma_px; outlier-free data): USAC_ACCURATE gets max(10 sigma, 0.5 px),
    which keeps every point, so its local optimization and final polish fit all points (a huge
    threshold such as 1.0 degrades USAC's polish: 0.13 deg on noise-free data). Classic RANSAC never
    refits, so it returns its best 5-point sample's model; it gets max(5 sigma, 0.5 px) (about 97-99 %
    of the points kept), because with a threshold that keeps everything every sample ties and the
    first one wins (median rotation errors of ~17 deg measured). Real data: ``default``.
    """
    if context and "sigma_px" in context:
        k = 5.0 if flag == "RANSAC" else 10.0
        return max(k * float(context["sigma_px"]), 0.5) / SYNTH_FOCAL_PX
    return default


def make_opencv(name: str = OPENCV, default_threshold: float = 1.5e-3, prob: float = 0.999) -> Method | None:
    """OpenCV 5-point (USAC_ACCURATE or classic RANSAC) + recoverPose; None if cv2 is absent."""
    try:
        import cv2
    except ImportError:  # pragma: no cover - cv2 is a pinned dependency
        return None
    flag_name = OPENCV_VARIANTS[name]
    flag = getattr(cv2, flag_name)

    def run(f1, f2, weights=None, context=None):
        t0 = time.perf_counter()
        f1 = np.asarray(f1, float)
        f2 = np.asarray(f2, float)
        front = (f1[:, 2] > 1e-6) & (f2[:, 2] > 1e-6)  # f / f_z needs points in front of the plane
        if front.sum() < MIN_OPENCV_PAIRS:
            return MethodOutput(None, None, "insufficient_data", time_s=time.perf_counter() - t0,
                                n_used=int(front.sum()))
        p1 = np.ascontiguousarray(f1[front, :2] / f1[front, 2:])
        p2 = np.ascontiguousarray(f2[front, :2] / f2[front, 2:])
        thr = opencv_threshold(flag_name, context, default_threshold)
        try:
            E, mask = cv2.findEssentialMat(p1, p2, focal=1.0, pp=(0.0, 0.0), method=flag, prob=prob,
                                           threshold=thr)
            if E is None or E.shape[0] < 3:
                return MethodOutput(None, None, "solver_failure", time_s=time.perf_counter() - t0)
            E = E[:3]  # several solutions may be stacked (3k x 3): take OpenCV's first
            _, Rc, tc, _ = cv2.recoverPose(E, p1, p2, focal=1.0, pp=(0.0, 0.0), mask=mask.copy())
        except cv2.error as exc:
            return MethodOutput(None, None, "solver_failure", time_s=time.perf_counter() - t0,
                                info={"error": str(exc).splitlines()[-1][:200]})
        dt = time.perf_counter() - t0
        R, t = opencv_to_ours(Rc, tc)
        return MethodOutput(R, t, "uncertified", time_s=dt, n_used=int(mask.sum()), path=flag_name,
                            info={"threshold": thr})

    return Method(name, "opencv", False, run)


# ---------------------------------------------------------------------------------------- PoseLib
def poselib_available() -> bool:
    try:
        import poselib  # noqa: F401
    except Exception:
        return False
    return True


def normalized_threshold(context: dict | None, default: float) -> float:
    """threshold_px / focal_px from the context (normalized units), else default."""
    ctx = context or {}
    if ctx.get("focal_px"):
        return float(ctx.get("threshold_px", 1.0)) / float(ctx["focal_px"])
    return default


def make_poselib(default_threshold: float = 1.5e-3) -> Method | None:
    """poselib.estimate_relative_pose with its default options but the threshold; None if absent."""
    try:
        import poselib
    except Exception:
        return None
    cam = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}

    def run(f1, f2, weights=None, context=None):
        t0 = time.perf_counter()
        f1 = np.asarray(f1, float)
        f2 = np.asarray(f2, float)
        front = (f1[:, 2] > 1e-6) & (f2[:, 2] > 1e-6)
        if front.sum() < MIN_OPENCV_PAIRS:
            return MethodOutput(None, None, "insufficient_data", time_s=time.perf_counter() - t0,
                                n_used=int(front.sum()))
        p1 = np.ascontiguousarray(f1[front, :2] / f1[front, 2:])
        p2 = np.ascontiguousarray(f2[front, :2] / f2[front, 2:])
        thr = normalized_threshold(context, default_threshold)
        pose, info = poselib.estimate_relative_pose(p1, p2, cam, cam, {"max_epipolar_error": thr}, {})
        dt = time.perf_counter() - t0
        if info.get("num_inliers", 0) < 5:
            return MethodOutput(None, None, "no_consensus", time_s=dt, n_used=int(info.get("num_inliers", 0)))
        R, t = opencv_to_ours(np.asarray(pose.R), np.asarray(pose.t))
        inliers = np.zeros(len(f1), dtype=bool)
        inliers[np.flatnonzero(front)[np.asarray(info["inliers"], dtype=bool)]] = True
        return MethodOutput(R, t, "uncertified", time_s=dt, n_used=int(info["num_inliers"]),
                            path="LO-RANSAC", info={"threshold": thr, "inliers": inliers, "poselib_pose": pose})

    return Method(POSELIB, "poselib", False, run)


# ----------------------------------------------------------------------------------- nonmin-pose
@contextlib.contextmanager
def _c_stdout_to_devnull():
    """SDPA prints 'Strange behavior : primal < dual ...' on C stdout; keep it out of the bar/logs."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real fd 1 (e.g. captured): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def nonmin_available() -> bool:
    try:
        import nonmin_pose  # noqa: F401
    except Exception:  # ImportError, or a broken binary extension
        return False
    return True


def make_nonmin(model: str) -> Method | None:
    """Adapter for one nonmin-pose model; None when the package is absent."""
    try:
        import nonmin_pose
    except Exception:
        return None
    solver = getattr(nonmin_pose, model)()  # builds its constraint set once; reused per call

    def run(f1, f2, weights=None, context=None):
        t0 = time.perf_counter()
        f0 = np.ascontiguousarray(np.asarray(f1, float).T)
        g1 = np.ascontiguousarray(np.asarray(f2, float).T)
        w = None if weights is None else np.asarray(weights, float).reshape(-1)
        try:
            with _c_stdout_to_devnull():
                sol = solver(f0, g1, w)
        except Exception as exc:  # SDPA failures surface as assertion/numerical errors
            return MethodOutput(None, None, "solver_failure", time_s=time.perf_counter() - t0,
                                info={"error": repr(exc)[:200]})
        dt = time.perf_counter() - t0
        R = np.asarray(sol["R01"], float)
        t = np.asarray(sol["t01"], float).reshape(3)
        t = t / np.linalg.norm(t)
        status = "pure_rotation" if sol.get("is_pure_rot") else "uncertified"
        return MethodOutput(R, t, status, self_optimal=bool(sol.get("is_optimal")), time_s=dt,
                            n_used=f0.shape[1], path=model)

    return Method(model, "nonmin-pose", False, run)


# ----------------------------------------------------------------------------------- registry
def known_names() -> list[str]:
    """Every method name the bench knows, in display order (ours from core.METHODS at run time)."""
    return list(core.METHODS) + list(OPENCV_VARIANTS) + [POSELIB] + list(NONMIN_MODELS)


def parse_names(spec: list[str] | str | None) -> list[str]:
    """'sdp,8pt' or ['sdp', '8pt'] or None (all) -> names; 'all', 'ours', 'nonmin' expand."""
    if spec is None:
        return known_names()
    items = [spec] if isinstance(spec, str) else list(spec)
    out: list[str] = []
    for item in items:
        for name in (s.strip() for s in item.split(",")):
            if not name:
                continue
            expand = {"all": known_names(), "ours": list(core.METHODS), "nonmin": list(NONMIN_MODELS),
                      "nonmin-pose": list(NONMIN_MODELS), "cheap": [m for m in known_names()
                                                                    if m not in ("sdp",)]}
            for n in expand.get(name, [name]):
                if n not in out:
                    out.append(n)
    return out


def build(names: list[str], opencv_threshold: float = 1.5e-3,
          note: Callable[[str], None] = print) -> list[Method]:
    """Adapters for names; unknown names raise ValueError, an absent optional peer prints a note."""
    unknown = [n for n in names if n not in known_names() and not _is_ours(n)]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; known: {known_names()}")
    methods: list[Method] = []
    nonmin_missing = False
    for n in names:
        if _is_ours(n):
            methods.append(_ours(n))
        elif n == POSELIB:
            m = make_poselib(opencv_threshold)
            if m is None:
                note("note: poselib is not installed (pip install -r requirements-bench.txt); skipping poselib")
            else:
                methods.append(m)
        elif n in OPENCV_VARIANTS:
            m = make_opencv(n, opencv_threshold)
            if m is None:
                note(f"note: cv2 not importable; skipping {n}")
            else:
                methods.append(m)
        else:
            m = make_nonmin(n) if not nonmin_missing else None
            if m is None:
                if not nonmin_missing:
                    note("note: nonmin-pose is not installed (pip install -r requirements-bench.txt); "
                         "skipping " + ", ".join(x for x in names if x in NONMIN_MODELS))
                nonmin_missing = True
            else:
                methods.append(m)
    return methods
