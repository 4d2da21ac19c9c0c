"""ukdyn: forward and inverse dynamics of constrained, underactuated mechanical
systems by the Udwadia–Kalaba equations and the Underactuation Equivalence
Principle (Pappalardo & Guida, 2018)."""

from .constraints import (
    AccelerationConstraint,
    Constraint,
    HolonomicConstraint,
    IndexOneForm,
    VelocityConstraint,
    index_one_form,
)
from .coordinates import Coordinates, coordinates
from .dynamics import forward_dynamics, state_function
from .errors import (
    ArgumentError,
    ConstraintError,
    DivergenceError,
    ExpressionError,
    InconsistentConstraintsError,
    InvalidSystemError,
    LinearizationError,
    MassMatrixError,
    ModelError,
    NonFiniteError,
    NotLinearInAccelerationError,
    OutputExistsError,
    OutputPathError,
    ParameterError,
    PlanningError,
    ShapeError,
    SingularConfigurationError,
    TextNotAllowedError,
    UkdynError,
    UnrealizableTrajectoryError,
)
from .integrators import RK4, ButcherTableau, integrate_fixed_step, rk_step
from .inverse import TrackingLaw
from .linearization import Linearization, linearize
from .model import MechanicalSystem, ModelProblem, NumericSystem, SystemTerms, validate_system
from .planning import (
    Path,
    Plan,
    TimeLaw,
    eight_path,
    ellipse_path,
    linear_time_law,
    paper_eight,
    paper_ellipse,
    quadratic_time_law,
)
from .simulate import SimulationResult, simulate
from .symbolic import SymbolicUK, symbolic_udwadia_kalaba
from .tracking_derivation import TrackingDerivation
from .tracking_numeric import NumericTrackingLaw, TrackingController
from .udwadia_kalaba import UKResult, udwadia_kalaba
from .underactuation import (
    InputRecovery,
    input_null_space,
    input_null_space_numeric,
    ratio_constraint,
    recover_inputs,
    underactuation_constraint,
    underactuation_terms,
)

__version__ = "0.1.0"

__all__ = [
    "AccelerationConstraint",
    "ArgumentError",
    "ButcherTableau",
    "Constraint",
    "ConstraintError",
    "Coordinates",
    "DivergenceError",
    "ExpressionError",
    "HolonomicConstraint",
    "InconsistentConstraintsError",
    "IndexOneForm",
    "InputRecovery",
    "Linearization",
    "LinearizationError",
    "MassMatrixError",
    "MechanicalSystem",
    "ModelError",
    "NonFiniteError",
    "NotLinearInAccelerationError",
    "NumericSystem",
    "NumericTrackingLaw",
    "OutputExistsError",
    "OutputPathError",
    "ParameterError",
    "Path",
    "Plan",
    "PlanningError",
    "RK4",
    "ShapeError",
    "SimulationResult",
    "SingularConfigurationError",
    "SymbolicUK",
    "SystemTerms",
    "TextNotAllowedError",
    "TimeLaw",
    "TrackingController",
    "TrackingDerivation",
    "TrackingLaw",
    "UKResult",
    "UkdynError",
    "UnrealizableTrajectoryError",
    "VelocityConstraint",
    "coordinates",
    "eight_path",
    "ellipse_path",
    "forward_dynamics",
    "index_one_form",
    "input_null_space",
    "input_null_space_numeric",
    "integrate_fixed_step",
    "linear_time_law",
    "linearize",
    "paper_eight",
    "paper_ellipse",
    "quadratic_time_law",
    "ratio_constraint",
    "recover_inputs",
    "rk_step",
    "simulate",
    "state_function",
    "symbolic_udwadia_kalaba",
    "udwadia_kalaba",
    "underactuation_constraint",
    "underactuation_terms",
    "__version__",
    "InvalidSystemError",
    "ModelProblem",
    "validate_system",
]
