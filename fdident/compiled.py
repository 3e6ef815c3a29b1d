"""Rig tests in compiled C with the fit's converged Radau IIA element.

Two simulations, each compiled once per model and cached
(:func:`fdident.integrate.build.shared_library`), with its whole loop in C (``compiled.c``):

- :class:`SampleMap`, a measured record with its periodic pre-roll, through the fit's own
  sample map: the element equations :func:`fdident.integrate.elements.sample_element` (the velocity
  of the sample's cubic Hermite interpolant at the stage times, x at the interval's
  midpoint), ``elements`` per sample;
- :class:`SineMap`, sine tests x(t) = a·sin(2πft) to periodic steady state, in normalised time
  τ = f·t, ``elements`` per output interval, with the analytic displacement and velocity at
  the stage times τ₀ + c_i·h (c = 1/3, 1) as the element's input (their sin and cos
  tabulated once per output grid, :meth:`SineMap.phases`); or, with ``stages=3``, order-5
  elements whose
  lengths RADAU5's embedded estimate sets (dense output between output points). As in the
  fit's map the balances are collocated in conservation form; with a moving piston the stored
  volume also changes through x:

      G_i = M⁻¹·(Q(X_i, x_i) − Q(x_in, x₀) − (h/f)·Σ_j a_ij·[b(X_j, x_j, v_j) + ∂Q/∂x·v_j]),

  (Q = ``DamperModel.storage``, b = ``DamperModel.flux``, M = ∂Q/∂X at x_in), the collocated
  form of d/dt Q(X, x(t)) = M·Ẋ + ∂Q/∂x·ẋ, which is the model's ODE M·Ẋ = b.

Every element is solved to max|G| ≤ 1e-10 [MPa, cm³] (:data:`fdident.integrate.radau.TOLERANCE`)
by the fit's element solver (``radau_element.h``); the C only gets there faster (a quadratic
predictor for the sine tests, the last increments for a record; simplified Newton with the
LU factors of an earlier element's ∂G/∂X, kept while it contracts at least 100-fold per
step, and the guess corrected by its error at the same element of the cycle before, a
record's in its pre-roll and first cycle; Newton steps that keep ∂G/∂X while the residual
falls fast; the stage LU with its loops written out, :func:`unrolled_lu`) and falls back to
the fit's damped, restarted Newton. A run whose element
did not converge reports its residual, and :class:`fdident.simulate.Simulator` raises on it.
"""

from __future__ import annotations

import ctypes
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib.resources import files

import casadi as ca
import numpy as np

from fdident.integrate.build import shared_library
from fdident.integrate.elements import (
    FAST_POW,
    generated_c,
    merged,
    sample_element,
    sine_element,
)
from fdident.integrate.inputs import unit_cycle
from fdident.integrate.radau import c_defines, tableau
from fdident.model.damper import OUTPUT_NAMES, DamperModel

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
_INT_P = ctypes.POINTER(ctypes.c_int)
_LONG_P = ctypes.POINTER(ctypes.c_longlong)
#: The counts a run adds to ``stats`` (the last two: 3-stage sine tests only).
_STATS = ("newton_iterations", "restarts", "refined_elements", "simplified_iterations",
          "elements")  # fmt: skip


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_DOUBLE_P)


def unrolled_lu(n: int) -> str:
    """C of ``lu_factor_pivots`` and ``lu_solve_pivots`` (``radau_element.h``) for n x n,
    their loops over rows and columns written out (``stage_lu_factor``, ``stage_lu_solve``;
    the row swaps of the pivots stay loops), for the element solver of this n (the
    ``STAGE_LU_FACTOR`` / ``STAGE_LU_SOLVE`` of the header): the same operations in the same
    order, so the same results to the last bit, in about half the instructions of the loops
    (no index arithmetic or loop tests; the solve's right-hand side in registers)."""
    f = ["static inline int stage_lu_factor(double *A, int *piv, int inverse) {",
         "  int r;", "  double big, q = 0.0, a = 0.0;"]  # fmt: skip
    for k in range(n):
        f.append(f"  r = {k}, big = fabs(A[{k + n * k}]);")
        f += [f"  if (fabs(A[{i + n * k}]) > big) big = fabs(A[{i + n * k}]), r = {i};"
              for i in range(k + 1, n)]  # fmt: skip
        f += ["  if (!(big > 0.0) || !(big < INFINITY)) return 0;", f"  piv[{k}] = r;",
              f"  if (r != {k})", f"    for (int j = 0; j < {n}; ++j) {{",
              f"      double t = A[{k} + {n} * j];", f"      A[{k} + {n} * j] = A[r + {n} * j];",
              f"      A[r + {n} * j] = t;", "    }"]  # fmt: skip
        if k + 1 < n:
            f.append("  if (inverse) {")
            f.append(f"    q = 1.0 / A[{k + n * k}], A[{k + n * k}] = q;")
            f += [f"    A[{i + n * k}] *= q;" for i in range(k + 1, n)]
            f.append("  } else {")
            f += [f"    A[{i + n * k}] /= A[{k + n * k}];" for i in range(k + 1, n)]
            f.append("  }")
        else:
            f.append(f"  if (inverse) A[{k + n * k}] = 1.0 / A[{k + n * k}];")
        for j in range(k + 1, n):
            f.append(f"  a = A[{k + n * j}];")
            f.append("  if (a != 0.0) {")
            f += [f"    A[{i + n * j}] -= A[{i + n * k}] * a;" for i in range(k + 1, n)]
            f.append("  }")
    f += ["  return 1;", "}"]
    b = ", ".join(f"b{i} = b[{i}]" for i in range(n))
    s = ["static inline void stage_lu_solve(const double *A, const int *piv, double *b,",
         "                                  int inverse) {",
         f"  for (int k = 0; k < {n}; ++k) {{", "    double t = b[k];", "    b[k] = b[piv[k]];",
         "    b[piv[k]] = t;", "  }", f"  double {b};"]  # fmt: skip
    for j in range(n):  # forward: L has a unit diagonal
        s += [f"  b{i} -= A[{i + n * j}] * b{j};" for i in range(j + 1, n)]
    for j in range(n - 1, -1, -1):  # back
        s.append(f"  if (inverse) b{j} *= A[{j + n * j}];")
        s.append(f"  else b{j} /= A[{j + n * j}];")
        s += [f"  b{i} -= A[{i + n * j}] * b{j};" for i in range(j)]
    s += [f"  b[{i}] = b{i};" for i in range(n)]
    s.append("}")
    defines = [
        "#define STAGE_LU_FACTOR(A, piv, inverse) stage_lu_factor(A, piv, inverse)",
        "#define STAGE_LU_SOLVE(A, piv, b, inverse) stage_lu_solve(A, piv, b, inverse)",
    ]
    return "\n".join(["#include <math.h>", *f, *s, *defines, ""])


class _Compiled:
    """Builds and loads the library of one element (``_element_functions``) and the driver."""

    name = ""
    defines = ""

    def __init__(self, model: DamperModel, elements: int, threads: int = 1, stages: int = 2):
        self.model = model
        self.n_x = model.n_states
        self.elements = int(elements)
        self.threads = max(1, int(threads))
        self.stages = int(stages)
        self._lib = ctypes.CDLL(str(shared_library(self.name, self.sources(), self.headers)))
        self.stats = dict.fromkeys(_STATS, 0)

    @staticmethod
    def _element_functions(model: DamperModel, stages: int = 2) -> list[ca.Function]:
        raise NotImplementedError

    headers = ("radau_element.h", "sample_input.h", "step_control.h")

    def sources(self) -> dict[str, str]:
        return self.library_sources(self.model, self.elements, self.stages)

    @classmethod
    def library_sources(cls, model: DamperModel, elements: int,
                        stages: int = 2) -> dict[str, str]:  # fmt: skip
        """C files of the library: the generated element and rig functions, and the driver."""
        m = model
        point = [m.state, m.displacement, m.velocity, m.p]
        element = cls._element_functions(model, stages)
        functions = [*element, ca.Function("rig_force", point, [m.force(*point)]),
                     ca.Function("rig_outputs", point, [m.outputs(*point)])]  # fmt: skip
        n_inputs = element[0].size1_in(2)  # the element's input u
        defines = (f"#define NX {m.n_states}\n#define NS {stages * m.n_states}\n"
                   f"#define NY {len(OUTPUT_NAMES)}\n#define N_ELEMENT_INPUTS {n_inputs}\n"
                   f"#define NE {int(elements)}\n{c_defines(tableau(stages))}"
                   f"{cls.defines}")  # fmt: skip
        driver = files("fdident").joinpath("compiled.c").read_text()
        lu = unrolled_lu(stages * m.n_states)
        return {f"{cls.name}_element.c": generated_c(cls.name, merged(functions), FAST_POW, True),
                f"{cls.name}.c": defines + lu + driver}  # fmt: skip

    def outputs(self, states: np.ndarray, x: np.ndarray, v: np.ndarray, p) -> dict:
        """As :meth:`fdident.model.damper.DamperModel.evaluate_outputs`, in C."""
        states = np.ascontiguousarray(np.asarray(states, dtype=float).T)  # (N, n_x)
        n = states.shape[0]
        x = np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float).ravel(), (n,)))
        v = np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=float).ravel(), (n,)))
        p = np.ascontiguousarray(np.asarray(p, dtype=float).ravel())
        y = np.empty((n, len(OUTPUT_NAMES)))
        if self._lib.outputs_at(ctypes.c_int(n), _pointer(states), _pointer(x), _pointer(v),
                                _pointer(p), _pointer(y)) != 0:  # fmt: skip
            raise MemoryError("the outputs could not allocate their work space")
        return dict(zip(OUTPUT_NAMES, np.ascontiguousarray(y.T), strict=True))

    def _count(self, stats: np.ndarray) -> None:
        for key, value in zip(_STATS, stats, strict=True):
            self.stats[key] += int(value)


@dataclass
class MeasuredRun:
    """Result of :meth:`SampleMap.run`."""

    start: np.ndarray  # (n_states,) start of the record, after the pre-roll (scaled)
    states: np.ndarray  # (n_states, n_samples) after each sample interval (scaled)
    residual: np.ndarray  # (n_samples,) largest element residual per sample [MPa, cm³]
    cycles: int  # pre-roll repetitions of the first cycle
    change: float  # peak change over the last pre-roll repetition [N]
    preroll_residual: float  # largest element residual of the pre-roll [MPa, cm³]


class SampleMap(_Compiled):
    """A measured record through the fit's sample map (``elements`` per sample interval)."""

    name = "sample_run"

    @staticmethod
    def _element_functions(model: DamperModel, stages: int = 2) -> list[ca.Function]:
        # The fit's element equations themselves (no sensitivities: no free parameters).
        if stages != 2:
            raise ValueError("measured inputs are integrated with the fit's 2-stage elements")
        return sample_element(model)[:2]

    def run(self, x0: np.ndarray, inputs: np.ndarray, p, n_cycle: int = 0,
            max_cycles: int = 1, steady_tolerance: float = 0.5) -> MeasuredRun:  # fmt: skip
        """Integrate one record from ``x0`` (n_states,).

        Parameters
        ----------
        inputs
            (5, n_samples) sample inputs (:data:`fdident.integrate.inputs.INPUTS`).
        p
            Full model parameter vector.
        n_cycle, max_cycles, steady_tolerance
            Pre-roll: the first ``n_cycle`` samples (0: none) are repeated from ``x0``, at most
            ``max_cycles`` times, until both force peaks change by less than
            ``steady_tolerance`` [N] from one repetition to the next.
        """
        x0 = np.ascontiguousarray(x0, dtype=float).ravel()
        u = np.ascontiguousarray(np.asarray(inputs, dtype=float).T)  # (samples, 5)
        p = np.ascontiguousarray(np.asarray(p, dtype=float).ravel())
        n = u.shape[0]
        if not 0 <= n_cycle <= n:  # the C reads the inputs of the pre-roll's samples
            raise ValueError(f"a pre-roll of {n_cycle} samples from a record of {n}")
        start, states, residual = np.empty(self.n_x), np.empty((n, self.n_x)), np.empty(n)
        cycles, change, preroll = ctypes.c_int(0), ctypes.c_double(0), ctypes.c_double(0)
        stats = np.zeros(len(_STATS), dtype=np.int64)
        status = self._lib.measured_run(
            ctypes.c_int(n), ctypes.c_int(n_cycle), _pointer(x0), _pointer(u), _pointer(p),
            ctypes.c_int(max_cycles), ctypes.c_double(steady_tolerance), _pointer(start),
            _pointer(states),
            _pointer(residual), ctypes.byref(cycles), ctypes.byref(change),
            ctypes.byref(preroll), stats.ctypes.data_as(_LONG_P),
        )  # fmt: skip
        if status != 0:
            raise MemoryError("the measured-input simulation could not allocate its work space")
        self._count(stats)
        return MeasuredRun(start, states.T, residual, cycles.value, change.value, preroll.value)


@dataclass
class SineRuns:
    """Result of :meth:`SineMap.run` for n runs (N output points per cycle)."""

    states: np.ndarray  # (n, n_states, N + 1) the last cycle, start and end included (scaled)
    cycles: np.ndarray  # (n,) cycles simulated
    change: np.ndarray  # (n,) peak change over the last cycle [N]
    residual: np.ndarray  # (n,) largest element residual [MPa, cm³]
    outputs: list | None = None  # per run, the outputs on the last cycle's grid, if asked


class SineMap(_Compiled):
    """Sine tests to periodic steady state, on threads: 2 stages, ``elements`` equal elements
    per output interval; 3 stages, error-controlled elements (``rtol``, ``atol`` of
    :meth:`run`), at most ``1 / elements`` of an output interval long."""

    name = "sine_runs"
    defines = "#define SINE_INPUT\n"

    @staticmethod
    def _element_functions(model: DamperModel, stages: int = 2) -> list[ca.Function]:
        return sine_element(model, stages)

    def phases(self, points: int) -> np.ndarray:
        """sin and cos of 2πτ at the start and stage times of each element of a cycle of
        ``points`` output intervals (2 stages; C's ``sine_phases``), computed once per grid:
        (points·elements, 2·(stages + 1))."""
        tables = self.__dict__.setdefault("_phases", {})
        if points not in tables:
            table = np.empty((points * self.elements, 2 * (self.stages + 1)))
            self._lib.sine_phases(ctypes.c_int(points), _pointer(table))
            tables[points] = table
        return tables[points]

    def run(self, amplitudes, frequencies, x0: np.ndarray, p, points: int, max_cycles: int,
            steady_tolerance: float, rtol: float = 1e-6, atol: float = 1e-8,
            max_element: float = 1.0, outputs: bool = False) -> SineRuns:  # fmt: skip
        """Simulate sine tests from ``x0`` (n_states, n) until their peaks settle.

        Parameters
        ----------
        amplitudes, frequencies
            Per run [m], [Hz].
        x0
            Start states (scaled), one column per run.
        p
            Full model parameter vector.
        points
            Output intervals per cycle.
        max_cycles, steady_tolerance
            At most this many cycles; settled when both force peaks change less than
            ``steady_tolerance`` [N] from one cycle to the next.
        rtol, atol, max_element
            3 stages: error allowed per element, relative and absolute [MPa, cm³], and the
            longest element [cycles] (2 stages: not used).
        outputs
            Also the model's outputs (:meth:`outputs`) on each run's last cycle, at
            x = a·sin 2πτ, v = 2πf·a·cos 2πτ, τ = i / points, computed on the run's thread.

        The runs are handed to the threads one at a time, in order, each to the first thread
        free (the cycles to steady state differ from run to run); every run is simulated
        alone from its own start, so the results do not depend on the thread count.
        """
        amp = np.ascontiguousarray(amplitudes, dtype=float).ravel()
        freq = np.ascontiguousarray(frequencies, dtype=float).ravel()
        n = amp.size
        x0 = np.ascontiguousarray(np.asarray(x0, dtype=float).T)  # (n, n_x)
        p = np.ascontiguousarray(np.asarray(p, dtype=float).ravel())
        states = np.empty((n, points + 1, self.n_x))
        cycles = np.zeros(n, dtype=np.intc)
        change, residual = np.empty(n), np.empty(n)
        threads = min(self.threads, n)
        stats = [np.zeros(len(_STATS), dtype=np.int64) for _ in range(threads)]
        results = [None] * n if outputs else None
        _, sin_phase, cos_phase = unit_cycle(points)  # the last cycle's grid
        pending = iter(range(n))
        lock = threading.Lock()
        phases = _pointer(self.phases(points)) if self.stages == 2 else None

        def worker(i):
            out = np.empty((points + 1, self.n_x))
            c = np.zeros(1, dtype=np.intc)
            d, r = np.empty(1), np.empty(1)
            while True:
                with lock:
                    k = next(pending, None)
                if k is None:
                    return
                a, f, x = amp[k : k + 1], freq[k : k + 1], x0[k]
                status = self._lib.sine_runs(
                    ctypes.c_int(1), _pointer(a), _pointer(f), _pointer(x), _pointer(p),
                    ctypes.c_int(points), ctypes.c_int(max_cycles),
                    ctypes.c_double(steady_tolerance), ctypes.c_double(rtol),
                    ctypes.c_double(atol), ctypes.c_double(max_element), phases,
                    _pointer(out), c.ctypes.data_as(_INT_P),
                    _pointer(d), _pointer(r), stats[i].ctypes.data_as(_LONG_P),
                )  # fmt: skip
                if status != 0:
                    raise MemoryError("the sine simulation could not allocate its work space")
                states[k], cycles[k], change[k], residual[k] = out, c[0], d[0], r[0]
                if outputs:
                    x_grid = amp[k] * sin_phase
                    v_grid = 2.0 * np.pi * freq[k] * amp[k] * cos_phase
                    results[k] = self.outputs(out.T, x_grid, v_grid, p)

        if threads > 1:
            with ThreadPoolExecutor(threads) as pool:
                list(pool.map(worker, range(threads)))
        elif threads:
            worker(0)
        for s in stats:
            self._count(s)
        return SineRuns(states.transpose(0, 2, 1), cycles.astype(int), change, residual, results)
