"""Tool and cutting physics: cutters and their shape, flute segments, materials and cutting
coefficients, the segment force model and stability lobes.

The names that other packages and the CLI use, re-exported lazily (``robomill._lazy``).
Anything else is imported from its module, ``robomill.cutting.<module>``.
"""

from robomill._lazy import lazy_exports

# name -> the module of this package that defines it
_EXPORTS = {
    "C_D":                   "_force_kernels",
    "C_N":                   "_force_kernels",
    "C_T":                   "_force_kernels",
    "segment_forces_kernel": "_force_kernels",
    "segment_wrench_kernel": "_force_kernels",
    "segment_surface_kernel": "_force_kernels",
    "classify_segments":     "_force_kernels",
    "map_prefix_counts":     "_force_kernels",
    "MODE_LENGTH":           "_force_kernels",
    "surface_predecessors":  "_force_kernels",
    "flute_segments":        "flutes",
    "ForceModel":            "forces",
    "directional_lobes":     "lobes",
    "frf_grid":              "lobes",
    "immersion_angles":      "lobes",
    "immersion_window":      "lobes",
    "lateral_window_map":    "lobes",
    "segment_directional_factor": "lobes",
    "tool_directional_factor": "lobes",
    "Lobes":                 "lobes",
    "stability_lobes":       "lobes",
    "ModalBasis":            "semidiscrete",
    "SD_IMMERSION_THRESHOLD": "semidiscrete",
    "critical_depth":        "semidiscrete",
    "directional_table":     "semidiscrete",
    "dominant_modes":        "semidiscrete",
    "fit_modes_2x2":         "semidiscrete",
    "immersion_ratio":       "semidiscrete",
    "semidiscrete_lobes":    "semidiscrete",
    "couple_rigid":          "receptance",
    "couple_spindle_nose":   "receptance",
    "coupled_grid":          "receptance",
    "coupled_modal_basis":   "receptance",
    "coupled_tcp_frf":       "receptance",
    "move_receptance":       "receptance",
    "read_tool_frf":         "receptance",
    "robot_tool_basis":      "receptance",
    "robot_tool_frf":        "receptance",
    "SpindleToolFRF":        "receptance",
    "structure_note":        "receptance",
    "CuttingCoefficients":   "materials",
    "ToolFrameCoefficients": "materials",
    "flute_to_tool":         "materials",
    "tool_to_flute":         "materials",
    "get_material":          "materials",
    "CutterSpec":            "tools",
    "load_tool_library":     "tools",
    "resolve_cutter":        "tools",
    "ToolLibrary":           "tools",
    "ToolShape":             "toolshape",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
