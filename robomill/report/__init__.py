"""The HTML report over every stage's artefacts.

The names that other packages and the CLI use, re-exported lazily (``robomill._lazy``).
Anything else is imported from its module, ``robomill.report.<module>``.
"""

from robomill._lazy import lazy_exports

# name -> the module of this package that defines it
_EXPORTS = {
    "build_report": "report",
    "legend_below": "_figures",
    "margin_figure": "_figures",
    "png_bytes": "_figures",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
