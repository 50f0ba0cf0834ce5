"""Parameters of the relpose node (mirrored in config/relpose.yaml) and the per-input SolveConfig."""
from __future__ import annotations

from dataclasses import dataclass, fields

from rcl_interfaces.msg import FloatingPointRange, IntegerRange

from relpose_ros.batch.config import SOLVE_KEYS, SolveParams, choices

CHOICES = choices()


def _int_range(lo, hi):
    return {"integer_range": [IntegerRange(from_value=lo, to_value=hi, step=1)]}


def _float_range(lo, hi):
    return {"floating_point_range": [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]}


# name: (default, description, extra ParameterDescriptor fields)
PARAMETERS = {
    "method": ("auto", "solver: " + " | ".join(CHOICES["method"]), {}),
    "robust": ("ransac", "outlier handling: " + " | ".join(CHOICES["robust"]), {}),
    "min_pairs": (8, "inputs with fewer pairs are rejected (ERROR)", _int_range(5, 1_000_000)),
    "abs_tol": (1e-9, "certificate: certified iff gap <= max(abs_tol x smallest weight, rel_tol * cost)",
                _float_range(0.0, 1e-6)),
    "rel_tol": (1e-6, "certificate relative tolerance", _float_range(1e-15, 1e-3)),
    "queue_size": (1, "inputs waiting for the worker; the oldest is dropped when full",
                   {**_int_range(1, 1000), "read_only": True}),
    "qos_depth": (100, "keep-last depth of the reliable matches subscription (outputs: >= 100)",
                  {**_int_range(1, 1000), "read_only": True}),
    "reference_frame": ("", "frame_id of relative_pose; empty = the input's frame_id", {}),
    "max_pairs": (2000, "above it, evenly spaced pairs are kept (0 = no limit)", _int_range(0, 10_000_000)),
    "publish_uncertified": (True, "publish a pose for WARN results (uncertified, degenerate)", {}),
    "solver_process": (True, "solve in a child process so the executor stays responsive",
                       {"read_only": True}),
    "solver_workers": (1, "concurrent solves: worker threads, each with its own solver child (solver_process); "
                       "answers may then arrive out of input order", {**_int_range(1, 64), "read_only": True}),
    "solve_timeout": (2.0, "seconds per solve (solver_process): on expiry the child is killed and "
                      "replaced, the input gets an ERROR solver_timeout", _float_range(0.01, 3600.0)),
    "max_input_age": (1.0, "seconds since publication: older inputs are dropped when the worker takes "
                      "them or the solver child reaches them (counted in queue_dropped); 0 = no limit",
                      _float_range(0.0, 3600.0)),
    "state_period": (1.0, "seconds between '<node>: state' diagnostics",
                     {**_float_range(0.05, 60.0), "read_only": True}),
    "refine": ("sampson", "published pose: sampson (refined certified optimum) | none (certified optimum)", {}),
    "focal_px": (0.0, "camera focal length in pixels; 0 = the input's focal_px field, else the "
                 "camera_info topic's, else unknown (angular default threshold)", _float_range(0.0, 1e7)),
    "camera_info_topic": ("", "sensor_msgs/CameraInfo topic giving focal_px (sqrt(fx fy)) when neither "
                          "the parameter nor the input has it; empty = none", {"read_only": True}),
    "threshold_px": (1.0, "inlier threshold and refinement loss scale in pixels (with focal_px)",
                     _float_range(1e-3, 1e3)),
}


@dataclass(frozen=True)
class SolveConfig:
    """The parameters one input is handled with (a snapshot taken when it is received)."""

    method: str
    robust: str
    min_pairs: int
    abs_tol: float
    rel_tol: float
    max_pairs: int
    reference_frame: str
    publish_uncertified: bool
    solve_timeout: float
    max_input_age: float
    refine: str
    focal_px: float
    threshold_px: float

    def solve_kwargs(self, weights, focal_px) -> dict:
        """Keywords of solve_relative_pose: SolveParams' mapping, plus the input's weights and focal length."""
        params = SolveParams(**{k: getattr(self, k) for k in SOLVE_KEYS})
        return {**params.solve_kwargs(), "weights": weights, "focal_px": focal_px}


CONFIG_KEYS = tuple(f.name for f in fields(SolveConfig))


def solve_config(values: dict) -> SolveConfig:
    """SolveConfig from {parameter name: value} (extra keys ignored; KeyError when one is missing)."""
    return SolveConfig(**{k: values[k] for k in CONFIG_KEYS})


def choice_error(name: str, value) -> str | None:
    """Reason a value of a choice parameter is refused, None when it is fine."""
    if name in CHOICES and value not in CHOICES[name]:
        return f"{name} must be one of {CHOICES[name]}"
    return None
