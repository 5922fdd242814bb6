"""The flexible robot: description and Pinocchio model, stiffness, inverse kinematics,
rigid-body dynamics and the modal (vibration) model.

The names that other packages and the CLI use, re-exported lazily (``robomill._lazy``).
Anything else is imported from its module, ``robomill.robot.<module>``.
"""

from robomill._lazy import lazy_exports

# name -> the module of this package that defines it
_EXPORTS = {
    "design_matrix":          "identify",
    "StiffnessMeasurements":  "identify",
    "_alpha_cos_sin":         "_kernels",
    "_chain":                 "_kernels",
    "_chain_cs":              "_kernels",
    "_elastic_columns":       "_kernels",
    "elastic_modes":          "dynamics",
    "frf_csv_text":           "dynamics",
    "mass_matrix":            "dynamics",
    "read_frf_csv":           "dynamics",
    "read_modal_toml":        "dynamics",
    "elbow_phi_rad":          "ik",
    "_geometry":              "ik",
    "solve_ik":               "ik",
    "solve_ik_tool_axis":     "ik",
    "status_turn":            "ik",
    "tool_pose":              "ik",
    "build_robot":            "model",
    "DEFAULT_ROBOT_RESOURCE": "model",
    "RobotModel":             "model",
    "modal_model":            "vibration",
    "modal_step":             "vibration",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
