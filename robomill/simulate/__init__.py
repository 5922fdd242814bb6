"""Stage 3: the time-domain simulation of removal, cutting forces and the robot's deflection
with its dynamics; the validation passes and the robustness study.

The names that other packages and the CLI use, re-exported lazily (``robomill._lazy``).
Anything else is imported from its module, ``robomill.simulate.<module>``.
"""

from robomill._lazy import lazy_exports

# name -> the module of this package that defines it
_EXPORTS = {
    "Placement":         "simulation",
    "simulate":          "simulation",
    "SimulationOptions": "simulation",
    "SIMULATION_VERSION": "simulation",
    "read_simulation":   "simulation",
    "MemorySeries":      "series",
    "NpySeriesWriter":   "series",
    "SERIES":            "series",
    "nominal_check":     "validation",
    "NOMINAL_ARRAYS":    "validation",
    "placement_spec":    "validation",
    "robustness_study":  "validation",
    "run_trial_spec":    "validation",
    "summarise":         "validation",
    "Trial":             "validation",
    "trial_specs":       "validation",
    "worse_cuts":        "validation",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
