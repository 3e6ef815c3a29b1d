"""A fixed-step Radau IIA sample step with its own forward sensitivities, in SX.

Each sample interval [t_k, t_k+1] (velocity held, ``u = [x_mid, v, dt]``, time scaled
to τ ∈ [0, 1]) is split into ``elements`` Radau IIA elements (2 stages, order 3, L-stable;
the scheme of CasADi's ``collocation`` integrator with ``interpolation_order`` 2). The
stage states X of an element solve

    G(X; x_in, p) = X − x_in·[1; 1] − h·(A ⊗ I)·[f(X₁); f(X₂)] = 0,   x_out = X₂,

by ``newton_iterations`` full Newton steps from X = [x_in; x_in] (no step-size control, so
the map is smooth in the parameters). The sensitivities follow from the implicit function
theorem at the converged X, not by differentiating the iterations:

    dX/dx_in = J⁻¹·[I; I],   dX/dp = −J⁻¹·∂G/∂p,   J = ∂G/∂X,

and are chained over elements and samples: S = dx/d[x_node, p_free] (n_x × (n_x + n_free)).
Everything is SX, so the step can be compiled to C (:mod:`fdident.identify.compile`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from fdident.model.damper import DamperModel

#: Radau IIA, 2 stages: c = (1/3, 1).
RADAU_A = np.array([[5.0 / 12.0, -1.0 / 12.0], [3.0 / 4.0, 1.0 / 4.0]])
#: Newton step lengths tried per iteration (the one with the smallest residual is taken).
NEWTON_DAMPING = (1.0, 0.5, 0.25)


class RadauStep:
    """The sample map x_k → x_k+1 of a damper model and its sensitivities.

    Parameters
    ----------
    model
        :class:`fdident.model.damper.DamperModel`.
    free_index
        Positions in the model parameter vector of the parameters whose sensitivities are
        propagated.
    elements
        Radau elements per sample interval.
    newton_iterations
        Newton steps per element.

    Attributes
    ----------
    value
        ``(x, u, p) -> x_next``.
    sensitivity
        ``(x, S, u, p) -> (x_next, S_next, newton_residual)`` with S = dx/d[x_node, p_free]
        and the largest stage residual left by the Newton iteration.
    """

    def __init__(self, model: DamperModel, free_index, elements: int = 2,
                 newton_iterations: int = 8):  # fmt: skip
        self.model = model
        self.free_index = list(free_index)
        self.elements = int(elements)
        self.newton_iterations = int(newton_iterations)
        n_x = model.n_states
        self.n_directions = n_x + len(self.free_index)
        x = ca.SX.sym("x", n_x)
        sens = ca.SX.sym("S", n_x, self.n_directions)
        u = ca.SX.sym("u", 3)
        p = model.p
        newton, derivatives = self._element_functions(u, p)

        value, s_value, residual = x, sens, ca.SX(0)
        for _ in range(self.elements):
            stages = ca.vertcat(value, value)
            for _ in range(self.newton_iterations):
                stages = newton(stages, value, u, p)
            g, dx_in, dp = derivatives(stages, value, u, p)
            residual = ca.fmax(residual, ca.mmax(ca.fabs(g)))
            d_out = dx_in[n_x:, :]  # d x_out / d x_in
            s_value = ca.mtimes(d_out, s_value)
            s_value[:, n_x:] += dp[n_x:, :]
            value = stages[n_x:]
        self.value = ca.Function(
            "radau_step", [x, u, p], [value], ["x", "u", "p"], ["x_next"],
        )  # fmt: skip
        self.sensitivity = ca.Function(
            "radau_step_sens", [x, sens, u, p], [value, s_value, residual],
            ["x", "S", "u", "p"], ["x_next", "S_next", "newton_residual"],
        )  # fmt: skip

    def _element_functions(self, u, p):
        """Newton step and implicit-function derivatives of one element (SX functions)."""
        m, n_x = self.model, self.model.n_states
        h = 1.0 / self.elements
        stages = ca.SX.sym("X", 2 * n_x)
        x_in = ca.SX.sym("x_in", n_x)
        f = [u[2] * m.rhs(stages[i * n_x : (i + 1) * n_x], u[0], u[1], p) for i in range(2)]
        a = RADAU_A
        g = ca.vertcat(*[
            stages[i * n_x : (i + 1) * n_x] - x_in - h * (a[i, 0] * f[0] + a[i, 1] * f[1])
            for i in range(2)
        ])  # fmt: skip
        jac = ca.jacobian(g, stages)
        residual = ca.Function("radau_residual", [stages, x_in, u, p], [g])
        # Damped Newton: the orifice laws are square-root-like, on which a full step overshoots
        # to the mirror point; the step length with the smallest residual of 1, 1/2, 1/4 is kept.
        step = ca.solve(jac, g)
        best = stages - step
        best_norm = ca.sumsqr(residual(best, x_in, u, p))
        for length in NEWTON_DAMPING[1:]:
            trial = stages - length * step
            norm = ca.sumsqr(residual(trial, x_in, u, p))
            best = ca.if_else(norm < best_norm, trial, best)
            best_norm = ca.fmin(norm, best_norm)
        newton = ca.Function("radau_newton", [stages, x_in, u, p], [best])
        dg_dp = ca.jacobian(g, p)[:, self.free_index]
        rhs = ca.horzcat(ca.repmat(ca.SX.eye(n_x), 2, 1), -dg_dp)
        solved = ca.solve(jac, rhs)
        derivatives = ca.Function(
            "radau_derivatives", [stages, x_in, u, p],
            [g, solved[:, :n_x], solved[:, n_x:]],
        )  # fmt: skip
        return newton, derivatives
