"""The quarter car's compiled integrator: Radau IIA solved to convergence, with error control.

Each output interval [t_k, t_k+1] is split into equal Radau IIA elements, none longer than the
step-size controller asks for (``fdident/integrate/step_control.h``; no growth right after a
rejected element, as in RADAU5): 3 stages by default (``SolverSettings.radau_stages``: order 5,
:data:`fdident.integrate.radau.RADAU3`, RADAU5's embedded estimate; docs/model.md, "Order 5")
or 2 (c = (1/3, 1), order 3, L-stable: :data:`fdident.integrate.radau.RADAU2`, the scheme of
the fit's sample map; an embedded order-2 estimate). The car's balances are taken in
conservation form, d Q(y)/dt = F(y, t) (:meth:`fdident.ride.quarter_car.QuarterCar.balances`),
and the stage states Y of an element of length h that starts at t_e solve

    G(Y; y_in) = M(y_in)⁻¹·(Q(Y_i) − Q(y_in) − h·Σ_j a_ij·F(Y_j, t_e + c_j h)) = 0,
    y_out = Y_s,

with M = ∂Q/∂y, so that G is in state units (m, m/s, MPa, cm³). The road enters at the
stage times through the interval's cubic Hermite polynomial, as in the CVODES integrator.

Every element is solved by the element solver of all of fdident's Radau integrators
(``fdident/integrate/radau_element.h``). With 3 stages, first by RADAU5's transformed
simplified Newton on I⊗A − h·A_RK⊗B, A = M(y_in)⁻¹·M(Y₃), B = M(y_in)⁻¹·∂F/∂y(Y₃) taken at
the end of an element's first guess and held for the elements after while Newton contracts
fast, its LU factors (one real, one complex NX × NX system) kept while the element length
is unchanged; where that does not converge, again with A and B taken now, and if that fails
too the element is rejected and retried a quarter as long (RADAU5's way); only at the shortest
element (10⁻⁶ of a sample interval) by full Newton. With 2 stages, simplified Newton with the
factors of the last exact Jacobian, then full Newton with a line search, new guesses and
sub-elements. Every path ends on the same
residual test, in the units of the error control: converged when

    max_i |G_i| / (atol + rtol·|y_in,i|) ≤ NEWTON_FRACTION = 0.03,

so the Newton error is at most 3 % of the error each element may make (rtol =
``SolverSettings.element_tolerance``, atol = rtol/100; at the 3-stage default 6e-5,
|G_i| ≤ 1.8e-8 + 1.8e-6·|y_in,i| in state units). A run in which any element does not converge
raises :class:`fdident.errors.SimulationError` naming the time (never a silent result).

G, ∂G/∂Y and the car's outputs are CasADi SX functions generated to C and compiled with
the driver ``radau_car.c`` once per car and damper model
(:func:`fdident.integrate.build.shared_library`, cached on disk).
"""

from __future__ import annotations

import ctypes
from importlib.resources import files

import casadi as ca
import numpy as np

from fdident.errors import SimulationError
from fdident.integrate.build import shared_library
from fdident.integrate.elements import FAST_POW, generated_c, merged
from fdident.integrate.radau import (
    RADAU3_ESTIMATE,
    RADAU3_GAMMA0,
    tableau,
    transformation_defines,
)

#: Converged: largest stage residual, each state's in units of its error tolerance
#: atol + rtol·|y_in| (passed to ``radau_car.c``). 0.03 (RADAU5's largest default) rather than
#: 0.01: 13 % less CPU on bench_qcm.py, its errors unchanged.
NEWTON_FRACTION = 0.03
#: Number of car outputs (QuarterCar._equations) evaluated per sample.
N_OUTPUTS = 6

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
_STATS = (
    "newton_iterations",
    "simplified_iterations",
    "jacobians",
    "restarts",
    "elements",
    "rejected_elements",
    "elements_above_tolerance",
    "transformed_iterations",
    "transformed_fallbacks",
    "factorisations",
)


def elevation_at(road, tau):
    """Road elevation c0 + c1 τ + c2 τ² + c3 τ³ at τ seconds into a sample interval [m]."""
    return road[0] + tau * (road[1] + tau * (road[2] + tau * road[3]))


def element_functions(car, stages: int = 2) -> list[ca.Function]:
    """car_g, car_gj, car_err and car_out of one element of ``stages`` stages (``radau_car.c``)."""
    table = tableau(stages)
    n_x, n_car = car.n_states, len(car.CAR_PARAMETERS)
    stages_, y_in = ca.SX.sym("Y", stages * n_x), ca.SX.sym("y_in", n_x)
    road, p = ca.SX.sym("road", 4), ca.SX.sym("p", n_car + car.n_damper_parameters)
    h, tau0 = ca.SX.sym("h"), ca.SX.sym("tau0")
    car_p, damper_p = p[:n_car], p[n_car:]
    stage = [stages_[i * n_x : (i + 1) * n_x] for i in range(stages)]
    balances = []
    for i in range(stages):
        elevation = elevation_at(road, tau0 + table.c[i] * h)
        balances.append(car.balances(stage[i], elevation, car_p, damper_p))
    q_in, _ = car.balances(y_in, road[0], car_p, damper_p)
    scale = ca.jacobian(q_in, y_in)  # M = ∂Q/∂y at y_in: G in state units
    flux = [b[1] for b in balances]
    a = table.a

    def quadrature(i):
        total = a[i][0] * flux[0] + a[i][1] * flux[1]
        return total + a[i][2] * flux[2] if stages == 3 else total

    g = ca.vertcat(*[
        ca.solve(scale, balances[i][0] - q_in - h * quadrature(i)) for i in range(stages)
    ])  # fmt: skip
    _, flux_in = car.balances(y_in, elevation_at(road, tau0), car_p, damper_p)
    stored = [balances[i][0] - q_in for i in range(stages)]
    if stages == 2:
        # Embedded order-2 estimate over the nodes (0, 1/3, 1): h·(2/3 F(y_in) − F₁ + 1/3 F₂),
        # the difference of the Radau weights from an order-2 quadrature; in state units.
        # At the solved stages h·F = A⁻¹·ΔQ (ΔQ_i = Q(Y_i) − Q(y_in), A⁻¹ = [3/2 1/2; −9/2 5/2]),
        # so −h·F₁ + h·F₂/3 = −3 ΔQ₁ + ΔQ₂/3 and the stage fluxes need not be evaluated again.
        error = ca.solve(scale, 2.0 / 3.0 * h * flux_in - 3.0 * stored[0] + stored[1] / 3.0)
    else:
        # RADAU5's estimate (fdident.integrate.radau.RADAU3_ESTIMATE) in conservation form:
        # the increments Z_i are ΔQ_i, and (I − γ₀hJ)⁻¹ with J = M⁻¹·∂F/∂y is, applied to
        # M⁻¹·(..), (M − γ₀h·∂F/∂y)⁻¹·(..): state units.
        d, gamma = RADAU3_ESTIMATE, RADAU3_GAMMA0
        combination = h * flux_in + d[0] * stored[0] + d[1] * stored[1] + d[2] * stored[2]
        filter_ = scale - gamma * h * ca.jacobian(flux_in, y_in)
        error = ca.solve(filter_, gamma * combination)
    args = [stages_, y_in, road, p, h, tau0]
    state, x0 = ca.SX.sym("y", n_x), ca.SX.sym("x0")
    outputs = car.output_function(state, x0, car_p, damper_p)
    functions = [
        ca.Function("car_g", args, [g]),
        ca.Function("car_gj", args, [g, ca.densify(ca.jacobian(g, stages_))]),
        ca.Function("car_err", args, [error]),
        ca.Function("car_out", [state, x0, p], [ca.densify(outputs)]),
    ]
    if stages == 3:
        # The matrices of the transformed simplified Newton (radau_car.c): the stage Jacobian
        # ∂G/∂Y with the mass and ∂F/∂y of every stage taken at the last, Y₃, is I⊗A − h·A⊗B,
        # A = M(y_in)⁻¹·M(Y₃), B = M(y_in)⁻¹·∂F/∂y(Y₃). Taken at the end of the element's first
        # guess (not at y_in), a quarter fewer elements leave it for full Newton.
        end = stage[2]
        q_end, flux_end = car.balances(end, elevation_at(road, tau0 + h), car_p, damper_p)
        mass_end = ca.jacobian(q_end, end)
        mass = ca.densify(ca.solve(scale, mass_end))
        jac = ca.densify(ca.solve(scale, ca.jacobian(flux_end, end)))
        functions.append(ca.Function("car_jac", args, [mass, jac]))
        # The estimate before its filter, M⁻¹·(h·F(y_in) + Σ d_i ΔQ_i): with the real system
        # E₁ = λ/h·A − B of the transformed Newton (λ = 1/γ₀), err = E₁⁻¹·(this)/h, that is
        # (M(Y₃) − γ₀h·∂F/∂y(Y₃))⁻¹·γ₀·(h·F(y_in) + Σ d_i ΔQ_i): car_err's estimate with the
        # filter's matrices at Y₃ (those held), without evaluating ∂F/∂y again.
        functions.append(ca.Function("car_raw", args, [ca.solve(scale, combination)]))
        # RADAU5's second estimate after a rejected element: the same with F at y_in + err.
        shift = ca.SX.sym("err", n_x)
        _, flux_shifted = car.balances(y_in + shift, elevation_at(road, tau0), car_p, damper_p)
        shifted = combination + h * (flux_shifted - flux_in)
        functions.append(ca.Function("car_raw2", [*args, shift], [ca.solve(scale, shifted)]))
    return functions


def second_order_rows(mass, jac) -> int:
    """The largest m with rows i < m of ``mass`` (A) those of the identity and of ``jac`` (B)
    those of the identity shifted by m, structurally (constants in the SX expressions, for
    every state): the equations x_i' = x_(i+m) that RADAU5's transformed systems eliminate
    (``SECOND_ORDER_ROWS`` in ``radau_element.h``; 2 for the quarter car, its displacements).
    0 if there are none."""
    n = mass.shape[0]

    def unit(row, column):  # row of constants, 1 at ``column``, 0 elsewhere
        return all(
            row[j].is_constant() and float(row[j]) == (1.0 if j == column else 0.0)
            for j in range(n)
        )

    for m in range(n // 2, 0, -1):
        if all(unit(mass[i, :], i) and unit(jac[i, :], i + m) for i in range(m)):
            return m
    return 0


def jac_second_order_rows(jac: ca.Function) -> int:
    """:func:`second_order_rows` of the A, B that ``car_jac`` (3 stages) computes."""
    mass, jacobian = jac.call([ca.SX.sym(f"a{i}", jac.sparsity_in(i)) for i in range(jac.n_in())])
    return second_order_rows(mass, jacobian)


def library_sources(car, stages: int = 2) -> dict[str, str]:
    """C files of the quarter car's library: the generated element and outputs, the driver."""
    n_x = car.n_states
    functions = element_functions(car, stages)
    rows = jac_second_order_rows(functions[4]) if stages == 3 else 0
    defines = (f"#define NX {n_x}\n#define NSTAGES {stages}\n#define NS {stages * n_x}\n"
               f"#define NO {N_OUTPUTS}\n#define NEWTON_FRACTION {NEWTON_FRACTION!r}\n"
               f"#define SECOND_ORDER_ROWS {rows}\n"
               f"{tableau(stages).c_defines()}"
               f"{transformation_defines() if stages == 3 else ''}")  # fmt: skip
    driver = files("fdident.ride").joinpath("radau_car.c").read_text()
    element = generated_c("radau_car", merged(functions), FAST_POW, True)
    return {"radau_car_element.c": element, "radau_car.c": defines + driver}


class RadauCar:
    """Compiled Radau IIA integration of a :class:`fdident.ride.quarter_car.QuarterCar`.

    Parameters
    ----------
    car
        The quarter car (its balances, outputs and parameter layout are used).
    progress
        ``progress(message)`` is told when the C code is compiled.

    Raises
    ------
    fdident.errors.BuildError
        Without a working C compiler (:class:`fdident.errors.CompilerNotFoundError`; the
        caller falls back to CVODES) or if the compiler fails.
    """

    def __init__(self, car, progress=None, stages: int = 2):
        self.n_x = car.n_states
        self.stages = stages
        self.n_parameters = len(car.CAR_PARAMETERS) + car.n_damper_parameters
        headers = ("radau_element.h", "step_control.h")
        library = shared_library("radau_car", self.sources(car), headers, progress)
        self._lib = ctypes.CDLL(str(library))
        self._lib.car_radau.restype = ctypes.c_int
        self.stats = dict.fromkeys(_STATS, 0)

    def sources(self, car) -> dict[str, str]:
        """C files of the library (:func:`library_sources`)."""
        return library_sources(car, self.stages)

    def run(self, initial, hermite, road, p, step: float, solver):
        """Integrate over every sample interval.

        Parameters
        ----------
        initial
            State at t = 0 (n_x,).
        hermite
            (4, n_intervals) cubic Hermite coefficients of the road on each interval
            (elevation c0 + c1 τ + c2 τ² + c3 τ³, τ the time into the interval [s]).
        road
            Road elevation at the n_intervals + 1 sample times [m].
        p
            Car parameters then damper parameters (n_parameters,).
        step
            Sample interval [s].
        solver
            :class:`fdident.ride.config.SolverSettings`: elements at most ``max_step``
            long, error per element within ``element_tolerance`` (relative) and 1 % of it
            (absolute, state units).

        Returns
        -------
        states (n_x, n_intervals + 1) and outputs (N_OUTPUTS, n_intervals + 1).

        Raises
        ------
        SimulationError
            If an element did not converge (the run stops there; its time is named).
        """
        hermite = np.ascontiguousarray(np.asarray(hermite, dtype=float).T)
        n = hermite.shape[0]
        road = np.ascontiguousarray(road, dtype=float)
        p = np.ascontiguousarray(p, dtype=float)
        y0 = np.ascontiguousarray(initial, dtype=float)
        states = np.empty((n + 1, self.n_x))
        outputs = np.empty((n + 1, N_OUTPUTS))
        residual = np.full(n, np.nan)
        stats = np.zeros(len(_STATS), dtype=np.int64)
        status = self._lib.car_radau(
            ctypes.c_int(n), ctypes.c_double(step), ctypes.c_double(solver.max_step),
            ctypes.c_double(solver.element_tolerance),
            ctypes.c_double(0.01 * solver.element_tolerance),
            y0.ctypes.data_as(_DOUBLE_P), hermite.ctypes.data_as(_DOUBLE_P),
            road.ctypes.data_as(_DOUBLE_P), p.ctypes.data_as(_DOUBLE_P),
            states.ctypes.data_as(_DOUBLE_P), outputs.ctypes.data_as(_DOUBLE_P),
            residual.ctypes.data_as(_DOUBLE_P),
            stats.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
        )  # fmt: skip
        for key, value in zip(_STATS, stats, strict=True):
            self.stats[key] += int(value)
        if status < 0:
            raise MemoryError("the quarter-car integrator could not allocate its work space")
        if status > 0:
            interval = status - 1
            raise SimulationError(
                f"the Radau step did not converge at t = {interval * step:.4g} s of "
                f"{n * step:.4g} s (stage residual {residual[interval]:.3g} of the error "
                f"tolerance, above {NEWTON_FRACTION:g}); "
                "set solver.method: cvodes in the quarter-car file"
            )
        return states.T, outputs.T
