"""The fit's sample map: Radau IIA solved to convergence, with its own sensitivities.

Each sample interval [t_k, t_k+1] (inputs :data:`fdident.simulate.INPUTS`: x at its
midpoint, the velocity of its cubic Hermite interpolant at each stage time; time scaled to
τ ∈ [0, 1]) is split into ``elements`` Radau IIA elements (2 stages, order 3, L-stable;
the scheme of CasADi's ``collocation`` integrator with ``interpolation_order`` 2). The
stage states X of an element of length h solve

    G(X; x_in, p) = M(x_in)⁻¹·(Q(X_i) − Q(x_in) − h·Σ_j a_ij·b(X_j)) = 0,   x_out = X₂,

with the model's balances in conservation form, dQ/dt = b (``DamperModel.storage`` and
``flux``; M = ∂Q/∂x, so G = X − x_in − h·(A ⊗ I)·f(X) where M is constant).

The map is the root of these equations, found to max|G| ≤ 1e-10 [MPa, cm³] by Newton's
method with a backtracking line search (``radau_map.c``: first guess from the previous
element's stage increments, then from x_in, then from three sub-elements; a guess never
changes which root is returned). Its sensitivities follow from the implicit function
theorem at that root, so value and derivatives describe the same map:

    dX/dx_in = J⁻¹·[I; I],   dX/dp = −J⁻¹·∂G/∂p,   J = ∂G/∂X,

chained over elements and samples: S = dx/d[x_node, p_free] (n_x × (n_x + n_free)). A sample
that did not converge reports its residual; the fit warns about it (never silently).

G, ∂G/∂X and ∂G/∂p are CasADi SX functions, generated to C and compiled together with the
Newton driver (:mod:`fdident.identify.compile`); the chains run in C on ``threads`` threads.
"""

from __future__ import annotations

import ctypes
from concurrent.futures import ThreadPoolExecutor
from functools import cache
from importlib.resources import files

import casadi as ca
import numpy as np

from fdident.identify.compile import dense_lu_source, shared_library
from fdident.model.damper import DamperModel
from fdident.simulate import INPUTS

#: Radau IIA, 2 stages: c = (1/3, 1).
RADAU_A = np.array([[5.0 / 12.0, -1.0 / 12.0], [3.0 / 4.0, 1.0 / 4.0]])
#: Converged: largest stage residual [MPa, cm³] (as ``TOL_G`` in radau_map.c).
TOLERANCE = 1e-10

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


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
    """

    def __init__(self, model: DamperModel, free_index, elements: int = 2, threads: int = 2,
                 progress=None):  # fmt: skip
        self.model = model
        self.free_index = list(free_index)
        self.elements = int(elements)
        self.threads = max(1, int(threads))
        self.n_x = model.n_states
        self.n_directions = self.n_x + len(self.free_index)
        library = shared_library("radau_map", self._source(), progress)
        self._lib = ctypes.CDLL(str(library))
        self._lib.radau_map.restype = ctypes.c_int
        self.stats = {"newton_iterations": 0, "restarts": 0}

    def _element_functions(self) -> list[ca.Function]:
        m, n_x = self.model, self.n_x
        stages, x_in = ca.SX.sym("X", 2 * n_x), ca.SX.sym("x_in", n_x)
        # Element input: x at the sample's midpoint, the velocity at each stage time, dt.
        u, p, h = ca.SX.sym("u", 4), m.p, ca.SX.sym("h")
        stage = [stages[i * n_x : (i + 1) * n_x] for i in range(2)]
        # Conservation form (DamperModel.storage/flux): Q(X_i) − Q(x_in) = h·Σ a_ij·b(X_j),
        # scaled by the storage Jacobian at x_in so that G is in state units. Through the
        # accumulator's stop its compliance changes 10⁴-fold; the form ẋ = M(x)⁻¹·b(x)
        # then has folds in G (no root near the path) that this form does not.
        q_in = m.storage(x_in, u[0], p)
        scale = ca.jacobian(q_in, x_in)
        b = [u[3] * m.flux(stage[i], u[0], u[1 + i], p) for i in range(2)]
        a = RADAU_A
        g = ca.vertcat(*[
            ca.solve(scale, m.storage(stage[i], u[0], p) - q_in
                     - h * (a[i, 0] * b[0] + a[i, 1] * b[1]))
            for i in range(2)
        ])  # fmt: skip
        args = [stages, x_in, u, p, h]
        dg_dp = ca.jacobian(g, p)[:, self.free_index]
        return [
            ca.Function("radau_g", args, [g]),
            ca.Function("radau_gj", args, [g, ca.densify(ca.jacobian(g, stages))]),
            ca.Function("radau_gp", args, [ca.densify(dg_dp)]),
        ]

    def _source(self) -> str:
        generator = ca.CodeGenerator("radau_map.c", {"with_header": False})
        for function in self._element_functions():
            generator.add(function)
        defines = (f"#define NX {self.n_x}\n#define NS {2 * self.n_x}\n"
                   f"#define NF {len(self.free_index)}\n#define NE {self.elements}\n")  # fmt: skip
        return generator.dump() + "\n" + defines + element_solver_source()

    def run(self, x0: np.ndarray, inputs: np.ndarray, p, sensitivities: bool = True,
            lengths=None):  # fmt: skip
        """Integrate chains of samples.

        Parameters
        ----------
        x0
            (n_x, n_chains) start states.
        inputs
            (5, total samples) sample inputs, chain after chain
            (:func:`fdident.simulate.sample_inputs`).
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


def element_solver_source() -> str:
    """C of the converged Radau element (``radau_map.c``) with the dense LU it uses."""
    return dense_lu_source() + files("fdident.identify").joinpath("radau_map.c").read_text()


@cache
def _thread_pool(threads: int) -> ThreadPoolExecutor:
    """Worker threads shared by every map, started once (per call they cost ~5 ms each)."""
    return ThreadPoolExecutor(threads, thread_name_prefix="radau-map")
