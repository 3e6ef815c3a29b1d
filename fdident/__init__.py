"""fdident: model, simulate and identify passive frequency-dependent (FD) twin-tube dampers.

Pipeline::

    rig files -> Traces -> DamperModel + ParameterSet -> Simulator -> Fit -> Report / YAML
              -> QuarterCar study

``import fdident`` is light: it imports neither matplotlib nor h5py (plots and the
HDF5 store import them inside the functions that need them).
"""

from importlib.metadata import PackageNotFoundError, version

from fdident.errors import FdidentError
from fdident.parameters import PARAMETERS, ParameterSet, load_parameters, save_parameters

try:
    __version__ = version("fdident")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = [
    "PARAMETERS",
    "FdidentError",
    "ParameterSet",
    "__version__",
    "load_parameters",
    "save_parameters",
]
