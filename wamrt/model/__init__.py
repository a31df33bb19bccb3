"""The planar WAM model: parameter sets, derived constants, kinematics, dynamics, Cartesian terms, IK."""

from wamrt.model.cartesian import CartesianTerms, cartesian_terms, damped_inverse
from wamrt.model.dynamics import (
    DynamicsTerms,
    compute_all_terms,
    coriolis_matrix,
    coriolis_vector,
    forward_dynamics,
    friction_torque,
    gravity_torque,
    inverse_dynamics,
    mass_matrix,
    mass_matrix_dot,
    nonlinear_effects,
)
from wamrt.model.ik import analytic_ik, damped_ik, inverse_kinematics
from wamrt.model.kinematics import (
    elbow_position,
    forward_kinematics,
    jacobian,
    jacobian_det,
    jacobian_dot,
    tool_velocity,
)
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS, PARAMETER_SETS, TRUE_PARAMS, PlanarWamParams

__all__ = [
    "DATASHEET_PARAMS",
    "PARAMETER_SETS",
    "TRUE_PARAMS",
    "CartesianTerms",
    "DynamicsTerms",
    "PlanarWamModel",
    "PlanarWamParams",
    "analytic_ik",
    "cartesian_terms",
    "compute_all_terms",
    "coriolis_matrix",
    "coriolis_vector",
    "damped_ik",
    "damped_inverse",
    "elbow_position",
    "forward_dynamics",
    "forward_kinematics",
    "friction_torque",
    "gravity_torque",
    "inverse_dynamics",
    "inverse_kinematics",
    "jacobian",
    "jacobian_det",
    "jacobian_dot",
    "mass_matrix",
    "mass_matrix_dot",
    "nonlinear_effects",
    "tool_velocity",
]
