"""The damper's Radau IIA element equations, as CasADi SX functions.

Two inputs drive the damper: a measured record, through the sample inputs of
:mod:`fdident.integrate.inputs` (the fit's sample map and the compiled simulation of measured
records), and an analytic sine (the compiled sine tests). Each element function takes
``(X, x_in, u, p, h)``: the stacked stage states, the element's start state, its input, the
full model parameter vector and its length, as the C solver (``radau_element.h``) calls them.

The balances are collocated in conservation form, dQ/dt = b (``DamperModel.storage`` and
``flux``), scaled by the storage Jacobian M = ∂Q/∂x at x_in so that G is in state units
[MPa, cm³]:

    G_i = M⁻¹·(Q(X_i) − Q(x_in) − h·Σ_j a_ij·b(X_j)),   x_out = X₂.

Through the accumulator's stop its compliance changes 10⁴-fold; the form ẋ = M(x)⁻¹·b(x) then
has folds in G (no root near the path) that this form does not.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np

from fdident.integrate.radau import RADAU2, RADAU3_ESTIMATE, RADAU3_GAMMA0, tableau

#: Prefix of generated C (:func:`generated_c`): the orifice law's (u² + w²)^(±1/4) by square
#: roots (1 ulp from pow, a third of the cost: pow was the largest single item in profiles of
#: the element functions), and fmin/fmax (the smoothsteps' clamps) inline instead of calls
#: into the C library, with the library's results for every argument (x86's minsd/maxsd:
#: the second argument when the two are equal; the other argument when one is NaN). Used by
#: the compiled simulation (fdident.compiled) and the quarter car (fdident.ride.radau_car).
FAST_POW = """#include <math.h>
static inline double fast_pow(double x, double y) {
  if (y == 0.25) return sqrt(sqrt(x));
  if (y == -0.75) { double r = sqrt(sqrt(x)); return 1.0 / (r * r * r); }
  return pow(x, y);
}
static inline double fast_fmin(double x, double y) { return (x < y || y != y) ? x : y; }
static inline double fast_fmax(double x, double y) { return (x > y || y != y) ? x : y; }
#define pow(x, y) fast_pow(x, y)
#define fmin(x, y) fast_fmin(x, y)
#define fmax(x, y) fast_fmax(x, y)
"""

#: Names of the element functions, in the order :func:`sample_element` returns them.
FUNCTION_NAMES = ("radau_g", "radau_gj", "radau_gp")


def sample_element(model, free_index=()) -> list[ca.Function]:
    """G, (G, ∂G/∂X) and ∂G/∂p_free of one element of a sample interval.

    The element input is u = (x_mid [m], v(t₁), v(t₂) [m/s], Δt [s]): x at the sample's
    midpoint and the velocity of its cubic Hermite interpolant at the two stage times (built
    from the sample inputs by ``element_input`` in ``sample_input.h``); h is the element's
    share of the sample in normalised time τ ∈ [0, 1], so the rates are multiplied by Δt.
    """
    m, n_x = model, model.n_states
    stages, x_in = ca.SX.sym("X", 2 * n_x), ca.SX.sym("x_in", n_x)
    u, p, h = ca.SX.sym("u", 4), m.p, ca.SX.sym("h")
    stage = [stages[i * n_x : (i + 1) * n_x] for i in range(2)]
    q_in = m.storage(x_in, u[0], p)
    scale = ca.jacobian(q_in, x_in)
    b = [u[3] * m.flux(stage[i], u[0], u[1 + i], p) for i in range(2)]
    a = RADAU2.a
    g = ca.vertcat(*[
        ca.solve(scale, m.storage(stage[i], u[0], p) - q_in
                 - h * (a[i][0] * b[0] + a[i][1] * b[1]))
        for i in range(2)
    ])  # fmt: skip
    args = [stages, x_in, u, p, h]
    dg_dp = ca.jacobian(g, p)[:, list(free_index)]
    return [
        ca.Function("radau_g", args, [g]),
        ca.Function("radau_gj", args, [g, ca.densify(ca.jacobian(g, stages))]),
        ca.Function("radau_gp", args, [ca.densify(dg_dp)]),
    ]


def sine_element(model, stages: int = 2) -> list[ca.Function]:
    """G and (G, ∂G/∂X) of one element of a sine test x(t) = a·sin(2πft), ``stages`` stages;
    with 3 stages also the embedded error estimate ``radau_err`` (RADAU5's); last,
    ``radau_in``, the part of u the element's start gives.

    Time is normalised, τ = f·t. The input is u = (f [Hz], x₀, v₀, x₁, v₁, …, x_s, v_s, Q_in,
    M): the frequency, then the displacement [m] and velocity [m/s] of the sine at the
    element's start τ₀ (x₀, v₀) and at its stage times τ₀ + c_i·h (:func:`sine_input` gives
    them from the amplitude, the frequency, τ₀ and h), then Q_in = Q(x_in, x₀) (n_x) and the
    entries of M = ∂Q/∂x_in there that are not constant, from the function ``radau_in``
    (x_in, u, p) -> (Q_in, M), which reads only u's x₀. The C driver sets u once per
    element: the sine and the start's storage are then not evaluated again at every Newton
    step (the same operations on the same values as when G evaluated them itself, so the
    same G to the last bit). With a moving piston the stored volume also changes through x:

        G_i = M⁻¹·(Q(X_i, x_i) − Q(x_in, x₀) − (h/f)·Σ_j a_ij·[b(X_j, x_j, v_j) + ∂Q/∂x·v_j]),

    the collocated form of d/dt Q(X, x(t)) = M·Ẋ + ∂Q/∂x·ẋ, which is the model's ODE M·Ẋ = b.
    The estimate (:data:`fdident.integrate.radau.RADAU3_ESTIMATE`) is taken in the same form,
    the increments Z_i being ΔQ_i = Q(X_i, x_i) − Q(x_in, x₀) and F the rate above per unit τ:

        err = (M − γ₀h·∂F/∂X)⁻¹·γ₀·(h·F(x_in, τ₀) + Σ_i d_i·ΔQ_i)   [MPa, cm³].
    """
    m, n_x, table = model, model.n_states, tableau(stages)
    stages_, x_in = ca.SX.sym("X", stages * n_x), ca.SX.sym("x_in", n_x)
    p, h = m.p, ca.SX.sym("h")
    model_scale = ca.jacobian(m.storage(x_in, m.displacement, p), x_in)
    varying = [k for k in range(model_scale.nnz()) if not model_scale.nz[k].is_constant()]
    n_sine = 3 + 2 * stages  # f, then x and v at the start and at each stage time
    u = ca.SX.sym("u", n_sine + n_x + len(varying))
    frequency = u[0]

    def displacement(k):  # x [m] and v [m/s] at the start (k = 0) or at stage k
        return u[1 + 2 * k], u[2 + 2 * k]

    dq_dx = ca.jacobian(m.storage(m.state, m.displacement, p), m.displacement)

    def rate(state, xi, vi):  # dQ/dτ along the sine
        q_x = ca.substitute(dq_dx, ca.vertcat(m.state, m.displacement), ca.vertcat(state, xi))
        return (m.flux(state, xi, vi, p) + q_x * vi) / frequency

    stage = [stages_[i * n_x : (i + 1) * n_x] for i in range(stages)]
    x0, v0 = displacement(0)
    q_in = u[n_sine : n_sine + n_x]
    scale = ca.SX(model_scale)  # M = ∂Q/∂x at (x_in, x₀): its constant entries as they are
    for i, k in enumerate(varying):
        scale.nz[k] = u[n_sine + n_x + i]
    start = m.storage(x_in, x0, p)  # what radau_in gives for Q_in
    stored, rates = [], []
    for i in range(stages):
        xi, vi = displacement(1 + i)
        stored.append(m.storage(stage[i], xi, p))
        rates.append(rate(stage[i], xi, vi))  # per unit τ
    a = table.a

    def quadrature(i):
        total = a[i][0] * rates[0] + a[i][1] * rates[1]
        return total + a[i][2] * rates[2] if stages == 3 else total

    g = ca.vertcat(*[
        ca.solve(scale, stored[i] - q_in - h * quadrature(i)) for i in range(stages)
    ])  # fmt: skip
    args = [stages_, x_in, u, p, h]
    functions = [
        ca.Function("radau_g", args, [g]),
        ca.Function("radau_gj", args, [g, ca.densify(ca.jacobian(g, stages_))]),
    ]
    if stages == 3:
        d, gamma = RADAU3_ESTIMATE, RADAU3_GAMMA0
        rate_in = rate(x_in, x0, v0)
        increments = [stored[i] - q_in for i in range(3)]
        combination = h * rate_in + sum(d[i] * increments[i] for i in range(3))
        filter_ = scale - gamma * h * ca.jacobian(rate_in, x_in)
        functions.append(ca.Function("radau_err", args, [ca.solve(filter_, gamma * combination)]))
    start_scale = ca.jacobian(start, x_in)
    if start_scale.sparsity() != model_scale.sparsity():
        raise RuntimeError("the storage Jacobian's sparsity depends on the displacement")
    entries = [start_scale.nz[k] for k in varying]
    functions.append(ca.Function("radau_in", [x_in, u, p], [ca.vertcat(start, *entries)]))
    return functions


def sine_input(amplitude, frequency, tau0, h, stages: int = 2) -> list:
    """The sine's part of the input u of :func:`sine_element` for the element of length h
    from τ₀ of the sine x = a·sin 2πτ, v = 2πf·a·cos 2πτ: [f, x(τ₀), v(τ₀), x(τ₀ + c₁h),
    v(τ₀ + c₁h), …], each phase formed as 2π·(τ₀ + c_i·h) (the C driver's
    ``element_phases``, in the same order of operations). Works on numbers and on CasADi
    symbols; u's rest is ``radau_in``'s (:func:`element_input`)."""
    omega, speed = 2 * np.pi, 2 * np.pi * frequency * amplitude
    u = [frequency]
    for tau in [tau0, *[tau0 + c * h for c in tableau(stages).c]]:
        u += [amplitude * ca.sin(omega * tau), speed * ca.cos(omega * tau)]
    return u


def element_input(functions, amplitude, frequency, tau0, h, x_in, p, stages: int = 2) -> list:
    """The whole input u of the element functions of :func:`sine_element` (``functions``,
    ``radau_in`` last) at the element of length h from τ₀ that starts at x_in."""
    u = sine_input(amplitude, frequency, tau0, h, stages)
    n_in = functions[-1].size1_in(1) - len(u)
    start = functions[-1](x_in, [*u, *[0.0] * n_in], p)
    return [*u, *np.asarray(start, dtype=float).ravel()]


def merged(functions) -> list[ca.Function]:
    """The SX ``functions`` with their common subexpressions merged (CasADi's ``cse``).

    Expressions built twice (the orifices' sqrt(2/ρ), a stage's gas law in both its storage
    and its flux) are then evaluated once per call: the same operations on the same values,
    so the same results to the last bit, in fewer operations (the quarter car's G: 1463 ->
    1330, its square roots 12 -> 1).
    """
    return [ca.Function(f.name(), f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out(),
                        {"cse": True}) for f in functions]  # fmt: skip


#: CasADi's scalar helpers (casadi_fmin, casadi_fmax, casadi_sq) as generated: external
#: functions, which gcc does not inline into a -fPIC library (another library could replace
#: them): the quarter car's G called them 84 times per evaluation.
_HELPER = re.compile(r"^casadi_real (casadi_(?:fmin|fmax|sq))\(", re.MULTILINE)


def generated_c(name: str, functions, prefix: str = "", inline_helpers: bool = False) -> str:
    """The CasADi-generated C of ``functions`` (one translation unit), after ``prefix``; with
    ``inline_helpers``, CasADi's scalar helpers made ``static inline`` (the same operations,
    so the same results to the last bit, without a call each)."""
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for function in functions:
        generator.add(function)
    code = generator.dump()
    if inline_helpers:
        code = _HELPER.sub(r"static inline casadi_real \1(", code)
    return prefix + code
