"""The fit's sample map: Radau IIA solved to convergence, with its own sensitivities.

Each sample interval [t_k, t_k+1] (inputs :data:`fdident.integrate.inputs.INPUTS`: x at its
midpoint, the velocity of its cubic Hermite interpolant at each stage time; time scaled to
τ ∈ [0, 1]) is split into ``elements`` Radau IIA elements (2 stages, order 3, L-stable;
the scheme of CasADi's ``collocation`` integrator with ``interpolation_order`` 2). The
stage states X of an element of length h solve

    G(X; x_in, p) = M(x_in)⁻¹·(Q(X_i) − Q(x_in) − h·Σ_j a_ij·b(X_j)) = 0,   x_out = X₂,

with the model's balances in conservation form, dQ/dt = b (``DamperModel.storage`` and
``flux``; M = ∂Q/∂x, so G = X − x_in − h·(A ⊗ I)·f(X) where M is constant).

The map is the root of these equations, found to max|G| ≤ 1e-10 [MPa, cm³]
(:data:`fdident.integrate.radau.TOLERANCE`) by Newton's method with a backtracking line search
(``radau_element.h``, driven by ``radau_map.c``: first guess from the previous element's
stage increments, then from x_in, then from three sub-elements; a guess never
changes which root is returned). Its sensitivities follow from the implicit function
theorem at that root, so value and derivatives describe the same map:

    dX/dx_in = J⁻¹·[I; I],   dX/dp = −J⁻¹·∂G/∂p,   J = ∂G/∂X,

chained over elements and samples: S = dx/d[x_node, p_free] (n_x × (n_x + n_free)). A sample
that did not converge reports its residual; the fit warns about it (never silently).

G, ∂G/∂X and ∂G/∂p are CasADi SX functions (:func:`fdident.integrate.elements.sample_element`),
generated to C and compiled with the driver (:mod:`fdident.integrate.build`); the chains run in
C on ``threads`` threads. Without a C compiler the same equations and the same Newton method
run through CasADi (:mod:`fdident.integrate.casadi_map`).
"""

from __future__ import annotations

import ctypes
import warnings
from concurrent.futures import ThreadPoolExecutor
from importlib.resources import files

import numpy as np

from fdident.errors import CompilerNotFoundError
from fdident.integrate.build import shared_library
from fdident.integrate.elements import generated_c, sample_element
from fdident.integrate.inputs import INPUTS
from fdident.integrate.radau import TOLERANCE, c_defines
from fdident.model.damper import DamperModel

__all__ = ["TOLERANCE", "NoCompilerWarning", "RadauMap", "library_sources"]

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class NoCompilerWarning(RuntimeWarning):
    """The sample map runs without a C compiler (through CasADi, 10-20x slower)."""


def library_sources(model: DamperModel, free_index, elements: int) -> dict[str, str]:
    """C files of the sample map's library: the generated element and the driver."""
    n_x = model.n_states
    defines = (f"#define NX {n_x}\n#define NS {2 * n_x}\n#define NF {len(free_index)}\n"
               f"#define NE {int(elements)}\n{c_defines()}")  # fmt: skip
    driver = files("fdident.identify").joinpath("radau_map.c").read_text()
    return {
        "radau_map_element.c": generated_c("radau_map_element", sample_element(model, free_index)),
        "radau_map.c": defines + driver,
    }


#: Headers of fdident.integrate the driver includes.
HEADERS = ("radau_element.h", "sample_input.h")


class RadauMap:
    """The sample map x_k → x_k+1 of a damper model over chains of samples.

    Parameters
    ----------
    model
        :class:`fdident.model.damper.DamperModel`.
    free_index
        Positions in the model parameter vector of the parameters whose sensitivities are
        propagated.
    elements
        Radau elements per sample interval.
    threads
        Threads the chains are shared out on.
    progress
        ``progress(message)`` is told when the C code is compiled.

    Without a C compiler the same equations are solved by the same method through CasADi
    (:class:`fdident.integrate.casadi_map.CasadiSampleMap`), and one line says so: told to
    ``progress`` if given, else a :class:`NoCompilerWarning`.
    """

    def __init__(self, model: DamperModel, free_index, elements: int = 2, threads: int = 2,
                 progress=None):  # fmt: skip
        self.model = model
        self.free_index = list(free_index)
        self.elements = int(elements)
        self.threads = max(1, int(threads))
        self.n_x = model.n_states
        self.n_directions = self.n_x + len(self.free_index)
        self.stats = {"newton_iterations": 0, "restarts": 0}
        self._lib = self._fallback = None
        sources = library_sources(model, self.free_index, self.elements)
        try:
            library = shared_library("radau_map", sources, HEADERS, progress)
        except CompilerNotFoundError as exc:
            from fdident.integrate.casadi_map import CasadiSampleMap

            notice = (f"{exc}: the fit's sample map runs through CasADi, 10-20x slower "
                      "(install a C compiler or set $CC)")  # fmt: skip
            if progress is not None:
                progress(notice)
            else:
                warnings.warn(notice, NoCompilerWarning, stacklevel=2)
            self._fallback = CasadiSampleMap(sample_element(model, self.free_index),
                                             self.n_x, self.elements, self.threads)  # fmt: skip
            return
        self._lib = ctypes.CDLL(str(library))
        self._lib.radau_map.restype = ctypes.c_int

    @property
    def compiled(self) -> bool:
        """Whether the map runs compiled C (else through CasADi)."""
        return self._lib is not None

    def run(self, x0: np.ndarray, inputs: np.ndarray, p, sensitivities: bool = True,
            lengths=None):  # fmt: skip
        """Integrate chains of samples.

        Parameters
        ----------
        x0
            (n_x, n_chains) start states.
        inputs
            (5, total samples) sample inputs, chain after chain
            (:func:`fdident.integrate.inputs.sample_inputs`).
        p
            Full model parameter vector.
        sensitivities
            Also return dx/d[x0, p_free] per sample.
        lengths
            Samples of each chain (default: all chains of equal length).

        Returns
        -------
        states (n_x, total samples), sensitivities (n_x, total samples, n_x + n_free) or None,
        and the largest stage residual per sample.
        """
        if self._fallback is not None:
            out = self._fallback.run(x0, inputs, p, sensitivities, lengths)
            self.stats["newton_iterations"] += out[3]["newton_iterations"]
            self.stats["restarts"] += out[3]["restarts"]
            return out[:3]
        x0 = np.ascontiguousarray(np.asarray(x0, dtype=float).T)  # (chains, n_x)
        n_chains = x0.shape[0]
        u = np.ascontiguousarray(np.asarray(inputs, dtype=float).T)  # (samples, 5)
        if u.shape[1] != len(INPUTS):
            raise ValueError(f"sample inputs need {len(INPUTS)} rows {INPUTS}, got {u.shape[1]}")
        if lengths is None:
            lengths = np.full(n_chains, u.shape[0] // max(n_chains, 1))
        first = np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)])
        if first.size != n_chains + 1 or first[-1] != u.shape[0]:
            raise ValueError(f"chain lengths {list(lengths)} do not add up to {u.shape[0]} inputs")
        p = np.ascontiguousarray(np.asarray(p, dtype=float).ravel())
        total = int(first[-1])
        states = np.empty((total, self.n_x))
        sens = np.empty((total, self.n_directions, self.n_x)) if sensitivities else None
        residual = np.empty(total)
        # Chains are shared out on the threads in contiguous blocks of about equal samples.
        shares = min(self.threads, n_chains)
        cuts = np.searchsorted(first, np.linspace(0, total, shares + 1)[1:-1])
        bounds = np.unique(np.concatenate([[0], cuts, [n_chains]]))
        stats = [np.zeros(2, dtype=np.int64) for _ in bounds[:-1]]

        def chunk(i):
            lo, hi = bounds[i], bounds[i + 1]
            status = self._lib.radau_map(
                ctypes.c_int(hi - lo), first[lo:].ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
                x0[lo:].ctypes.data_as(_DOUBLE_P), u.ctypes.data_as(_DOUBLE_P),
                p.ctypes.data_as(_DOUBLE_P), states.ctypes.data_as(_DOUBLE_P),
                None if sens is None else sens.ctypes.data_as(_DOUBLE_P),
                residual.ctypes.data_as(_DOUBLE_P),
                stats[i].ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
            )  # fmt: skip
            if status != 0:
                raise MemoryError("the sample map could not allocate its work space")

        if len(bounds) > 2:
            list(_thread_pool(self.threads).map(chunk, range(len(bounds) - 1)))
        elif n_chains:
            chunk(0)
        counts = np.sum(stats, axis=0) if stats else np.zeros(2)
        self.stats["newton_iterations"] += int(counts[0])
        self.stats["restarts"] += int(counts[1])
        out_sens = None if sens is None else sens.transpose(2, 0, 1)
        return states.T, out_sens, residual


#: The maps' worker threads by thread count.
_POOLS: dict[int, ThreadPoolExecutor] = {}


def _thread_pool(threads: int) -> ThreadPoolExecutor:
    """Worker threads shared by every map, started once (per call they cost ~5 ms each)."""
    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="radau-map")
    return _POOLS[threads]


def stop_threads() -> None:
    """End the maps' worker threads (the next map starts them again), e.g. before the
    process forks (:mod:`fdident.analysis.workers` forks only a process of one thread)."""
    while _POOLS:
        _POOLS.popitem()[1].shutdown(wait=True)
