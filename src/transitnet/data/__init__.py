"""City data: the `City` model, loaders for the supported formats, validation, the registry,
and the stated limits of every user-given number (`data.limits`).

The names below are imported when first used, so that `data.limits` (which the command line
reads at start-up) loads without NumPy, SciPy and pandas.
"""

_EXPORTS = {"City": "city", "DesignConstraints": "city", "ExistingRoute": "city",
            "load_city_folder": "loaders", "load_mumford": "loaders", "load_city": "registry",
            "DATASETS": "registry"}
__all__ = list(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f"transitnet.data.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
