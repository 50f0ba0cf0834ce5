"""The node's solve parameters without ROS: read `ros__parameters` from a YAML file, map them to
solve_relative_pose keywords, and apply the node's input rules (min_pairs, max_pairs subsampling).

Node-only keys (queueing, QoS, frames, publishing, the child process) are read and ignored; an
unknown key is an error, so a typo never silently falls back to a default.
"""
from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml

SOLVE_KEYS = ("method", "robust", "min_pairs", "abs_tol", "rel_tol", "max_pairs", "refine", "threshold_px")
NODE_ONLY_KEYS = ("queue_size", "qos_depth", "reference_frame", "publish_uncertified", "solver_process",
                  "solver_workers", "solve_timeout", "max_input_age", "state_period",
                  "focal_px", "camera_info_topic")  # the batch takes each pair's camera's focal length
DEFAULT_FILE = "relpose.yaml"
NONE = "none"  # how a parameter spells solve_relative_pose's None (no robust mode, no refinement)


def choices() -> dict:
    """{parameter: allowed values} of the choice parameters: core's METHODS, ROBUST_MODES, REFINEMENTS."""
    from relpose_ros.core import METHODS, REFINEMENTS, ROBUST_MODES

    def spelled(values):
        return tuple(NONE if v is None else v for v in values)

    return {"method": METHODS, "robust": spelled(ROBUST_MODES), "refine": spelled(REFINEMENTS)}


def _core_value(text: str):
    return None if text == NONE else text


@dataclass(frozen=True)
class SolveParams:
    """The node's solve parameters (defaults: config/relpose.yaml)."""

    method: str = "auto"
    robust: str = "ransac"
    min_pairs: int = 8
    abs_tol: float = 1e-9
    rel_tol: float = 1e-6
    max_pairs: int = 2000
    refine: str = "sampson"
    threshold_px: float = 1.0

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    def solve_kwargs(self) -> dict:
        """Keywords of solve_relative_pose, exactly as the node passes them."""
        return {"method": self.method, "robust": _core_value(self.robust),
                "abs_tol": self.abs_tol, "rel_tol": self.rel_tol, "min_pairs": self.min_pairs,
                "refine": _core_value(self.refine), "threshold_px": self.threshold_px}


def default_params_file() -> Path:
    """config/relpose.yaml of the source tree, else the installed share/relpose_ros/config copy."""
    here = Path(__file__).resolve().parents[2] / "config" / DEFAULT_FILE
    if here.is_file():
        return here
    return Path(sys.prefix) / "share" / "relpose_ros" / "config" / DEFAULT_FILE


def load_params(path=None) -> SolveParams:
    """SolveParams from a ROS 2 parameter file (`<node>: ros__parameters: {...}`); ValueError if bad."""
    path = Path(path) if path is not None else default_params_file()
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f"cannot read parameter file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"parameter file {path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    return params_from_dict(_ros_parameters(doc, path))


def params_from_dict(values: dict) -> SolveParams:
    """Validate node parameter values (node-only keys ignored) into SolveParams."""
    unknown = sorted(set(values) - set(SOLVE_KEYS) - set(NODE_ONLY_KEYS))
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)}; known: "
                         f"{', '.join(SOLVE_KEYS + NODE_ONLY_KEYS)}")
    defaults = SolveParams()
    kw = {k: values.get(k, getattr(defaults, k)) for k in SOLVE_KEYS}
    try:
        p = SolveParams(method=str(kw["method"]), robust=str(kw["robust"]), min_pairs=int(kw["min_pairs"]),
                        abs_tol=float(kw["abs_tol"]), rel_tol=float(kw["rel_tol"]),
                        max_pairs=int(kw["max_pairs"]), refine=str(kw["refine"]),
                        threshold_px=float(kw["threshold_px"]))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"bad parameter value: {exc}") from None
    _check(p)
    return p


def _check(p: SolveParams) -> None:
    from relpose_ros.certificate.bound import MAX_ABS_TOL

    allowed = choices()
    for name in ("method", "robust"):
        if getattr(p, name) not in allowed[name]:
            raise ValueError(f"{name} {getattr(p, name)!r} not one of {', '.join(allowed[name])}")
    if p.min_pairs < 5 or p.max_pairs < 0:
        raise ValueError("min_pairs must be >= 5 and max_pairs >= 0")
    if not 0 <= p.abs_tol <= MAX_ABS_TOL or not 0 < p.rel_tol <= 1e-3:
        raise ValueError(f"abs_tol must be in [0, {MAX_ABS_TOL:g}] and rel_tol in (0, 1e-3]")
    if p.refine not in allowed["refine"] or not p.threshold_px > 0:
        raise ValueError("refine must be sampson or none and threshold_px > 0")


def _ros_parameters(doc, path) -> dict:
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a mapping '<node name>: ros__parameters: ...'")
    for node in doc.values():
        if isinstance(node, dict) and isinstance(node.get("ros__parameters"), dict):
            return node["ros__parameters"]
    raise ValueError(f"{path}: no 'ros__parameters' section")
