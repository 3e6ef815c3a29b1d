"""fdident: model, simulate and identify passive frequency-dependent (FD) twin-tube dampers.

Pipeline::

    rig files -> Traces -> DamperModel + ParameterSet -> Simulator -> Fit -> Report / YAML
              -> QuarterCar study

``import fdident`` is light: it imports neither matplotlib nor h5py (plots and the
HDF5 store import them inside the functions that need them).
"""

from fdident.errors import FdidentError

#: Names imported on first use (PEP 562), so that ``import fdident`` (and ``fdident
#: --help``, which imports it) does not pay for PyYAML and the parameter table, nor for the
#: package metadata behind ``__version__``.
_LAZY = {
    "PARAMETERS": "fdident.parameters",
    "ParameterSet": "fdident.parameters",
    "load_parameters": "fdident.parameters",
    "save_parameters": "fdident.parameters",
}


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("fdident")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            value = "0.0.0+unknown"
    elif name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
    else:
        raise AttributeError(f"module 'fdident' has no attribute {name!r}")
    globals()[name] = value
    return value


__all__ = [
    "PARAMETERS",
    "FdidentError",
    "ParameterSet",
    "__version__",
    "load_parameters",
    "save_parameters",
]
