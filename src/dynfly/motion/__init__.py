"""The paper's motion math in pure torch: B-spline bases and fits, flow matching and samplers, the dynamic-aware loss."""

from dynfly.motion.bspline import (
    FIT_METHODS,
    apply_fit,
    basis_matrix,
    decode,
    fit_control_points,
    fitting_matrix,
    knot_vector,
    resolve_degree,
)
from dynfly.motion.flow import (
    SOLVERS,
    evaluation_times,
    interpolate,
    sample,
    sample_on_grid,
    target_field,
    time_grid,
)
from dynfly.motion.losses import DynamicAwareLoss

__all__ = [
    "FIT_METHODS",
    "SOLVERS",
    "DynamicAwareLoss",
    "apply_fit",
    "basis_matrix",
    "decode",
    "evaluation_times",
    "fit_control_points",
    "fitting_matrix",
    "interpolate",
    "knot_vector",
    "resolve_degree",
    "sample",
    "sample_on_grid",
    "target_field",
    "time_grid",
]
