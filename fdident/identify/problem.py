"""The multiple-shooting least-squares problem over all runs of a data set at once.

Per run, shooting nodes every L samples carry the damper state as NLP variables;
CVODES integrates each interval through the *measured* displacement (linear
between samples) with exact forward sensitivities, and continuity constraints
close the gaps. The residuals are lifted (Gauss-Newton in lifted form, see
``../docs/model.md`` and NUMERICS): each residual e_k is an NLP variable with

    (F_model(t_k) + offset_run − F_measured(t_k)) / force_scale − e_k = 0,

and the objective ½‖e‖² has the constant Hessian diag(0, I), so IPOPT needs one
forward Jacobian per iteration and no second derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from fdident.errors import FitError
from fdident.identify.scaling import ParameterScaling
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES, ParameterSet
from fdident.simulate import filter_displacement

PRESSURE_BOUNDS = (1e-3, 60.0)  # node pressures [MPa]
PINNED_FIRST_NODE_STATES = (0, 1, 2, 3)  # every state of a run's first node


@dataclass
class RunLayout:
    """Where one run sits in the NLP: its nodes, samples and residuals."""

    name: str
    first_node: int
    n_nodes: int
    residual_samples: np.ndarray  # sample indices of the residuals
    residual_slice: slice  # position of those residuals in e
    force: np.ndarray  # measured force at the residual samples [N]


class ShootingProblem:
    """Builds the NLP once for given runs, start parameters and free parameters.

    Parameters
    ----------
    runs
        Sequence of :class:`fdident.rig.traces.Run` (time [s], displacement [m], force [N]).
    start
        Start (and fixed) parameter values.
    free
        Names of the free parameters; all others stay at their start values.
    settings
        :class:`fdident.identify.fit.FitSettings`.
    """

    def __init__(self, runs, start: ParameterSet, free: list[str], settings):
        self.runs = list(runs)
        self.start = start
        self.free = list(free)
        self.settings = settings
        self.model = DamperModel(settings.model_options)
        self.scaling = ParameterScaling.build(self.free, start, settings.scaling)
        self.n_free = len(self.free)
        self.n_offsets = len(self.runs) if settings.force_offset else 0
        self._layout()
        self._build()

    # Layout ---------------------------------------------------------------------------------

    def _layout(self):
        s = self.settings
        dts = np.concatenate([np.diff(r.time) for r in self.runs])
        self.samples_per_interval = max(1, int(round(s.interval / float(np.median(dts)))))
        L = self.samples_per_interval
        peak = max(float(np.max(np.abs(r.force))) for r in self.runs)
        self.force_scale = s.force_scale or max(1.0, 0.01 * peak)
        inputs, layouts, node = [], [], 0
        n_res = 0
        for run in self.runs:
            t = np.asarray(run.time)
            x = filter_displacement(t, np.asarray(run.displacement), s.input_cutoff)
            n_intervals = int(np.ceil((len(t) - 1) / L))
            dt = np.diff(t)
            u = np.vstack([0.5 * (x[1:] + x[:-1]), np.diff(x) / dt, dt])
            pad = n_intervals * L - u.shape[1]
            if pad:
                u = np.hstack([u, np.tile(np.array([[x[-1]], [0.0], [0.0]]), pad)])
            inputs.append(u)
            stride = 1
            if s.samples_per_cycle:
                per_cycle = 1.0 / (run.frequency * float(np.median(dt)))
                stride = max(1, int(per_cycle // s.samples_per_cycle))
            # The first interval is burn-in: the run's initial state is not fitted to it (its
            # fast pressures would only steer one or two samples through a violent transient).
            samples = np.arange(L + 1, len(t), stride)
            if samples.size == 0:
                raise FitError(f"run {run.name} is shorter than two shooting intervals")
            layouts.append(
                RunLayout(
                    run.name,
                    node,
                    n_intervals,
                    samples,
                    slice(n_res, n_res + len(samples)),
                    np.asarray(run.force)[samples],
                )  # fmt: skip
            )
            node += n_intervals
            n_res += len(samples)
        self.layouts = layouts
        self.n_nodes = node
        self.n_residuals = n_res
        self.inputs = np.hstack(inputs)

    # NLP ------------------------------------------------------------------------------------

    def parameter_vector(self, theta) -> ca.MX:
        """The full model parameter vector with the free entries taken from θ."""
        free_values = dict(zip(self.free, self.scaling.to_physical(theta), strict=True))
        return ca.vertcat(*[free_values.get(k, self.start[k]) for k in NAMES])

    def _interval_integrator(self) -> ca.Function:
        m, s, L = self.model, self.settings, self.samples_per_interval
        u = ca.SX.sym("u", 3)
        dae = {"x": m.state, "u": u, "p": m.p, "ode": u[2] * m.rhs(m.state, u[0], u[1], m.p)}
        if s.integrator == "collocation":
            # Radau IIA (3rd order), fixed steps: smooth in the parameters, no step-size noise.
            options = {
                "collocation_scheme": "radau",
                "interpolation_order": 2,
                "number_of_finite_elements": s.elements_per_sample,
                "simplify": True,
                "rootfinder": "newton",
                # Residuals are in MPa per sample; 1e-12 is below rounding for stiff samples.
                "rootfinder_options": {"abstol": 1e-9, "max_iter": 50},
            }
        else:
            # BDF orders above 2 are not A-stable; at order 3-5 CVODES failed its error test on
            # the lightly damped accumulator mode from IPOPT's node states.
            options = {
                "abstol": s.atol,
                "reltol": s.rtol,
                "max_num_steps": s.max_num_steps,
                "max_order": 2,
            }
        # Output grid 1..L, never t0 (CasADi issue 4383: wrong joint sensitivities with t0).
        grid = np.arange(1.0, L + 1.0)
        return ca.integrator("interval", s.integrator, dae, 0.0, grid, options)

    def _build(self):
        n_x, L = self.model.n_states, self.samples_per_interval
        theta = ca.MX.sym("theta", self.n_free)
        offsets = ca.MX.sym("offset", self.n_offsets)
        nodes = ca.MX.sym("nodes", n_x, self.n_nodes)
        e = ca.MX.sym("e", self.n_residuals)
        p = self.parameter_vector(theta)

        step = self._interval_integrator()
        # p (input 2) is shared by every interval: passed once, not repeated.
        mapped = step.map(
            "intervals", "thread", self.n_nodes, [2], [],
            {"max_num_threads": self.settings.threads},
        )  # fmt: skip
        xf = mapped(x0=nodes, p=p, u=ca.DM(self.inputs))["xf"]  # (n_x, L * n_nodes)

        continuity, residual_states, residual_offsets, measured = [], [], [], []
        for index, lay in enumerate(self.layouts):
            for j in range(lay.n_nodes - 1):
                node = lay.first_node + j
                continuity.append(nodes[:, node + 1] - xf[:, node * L + L - 1])
            columns = [(lay.first_node * L) + k - 1 for k in lay.residual_samples]
            residual_states.append(xf[:, columns])
            offset = offsets[index] if self.n_offsets else 0
            residual_offsets.append(ca.repmat(offset, len(columns), 1))
            measured.append(lay.force)
        states = ca.horzcat(*residual_states)
        force_map = self.model.force.map("forces", "serial", self.n_residuals, [1, 2, 3], [])
        force = force_map(states, 0, 0, p).T
        model_force = force + ca.vertcat(*residual_offsets)
        measured = ca.DM(np.concatenate(measured))
        residual = (model_force - measured) / self.force_scale - e

        self.w = ca.vertcat(theta, offsets, ca.vec(nodes), e)
        self.g = ca.vertcat(*continuity, residual) if continuity else residual
        self.n_continuity = n_x * (self.n_nodes - len(self.layouts))
        self.f = 0.5 * ca.sumsqr(e)
        self.index_theta = slice(0, self.n_free)
        self.index_offsets = slice(self.n_free, self.n_free + self.n_offsets)
        start_nodes = self.n_free + self.n_offsets
        self.index_nodes = slice(start_nodes, start_nodes + n_x * self.n_nodes)
        self.index_e = slice(self.index_nodes.stop, self.index_nodes.stop + self.n_residuals)
        self.n_w = self.index_e.stop
        self.residual_function = ca.Function("residual", [self.w], [model_force, measured])

    def bounds(self, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds; ``w0`` pins each run's first gas-volume state (see below)."""
        low, high = np.full(self.n_w, -np.inf), np.full(self.n_w, np.inf)
        low[self.index_theta], high[self.index_theta] = self.scaling.bounds()
        peak = max(float(np.max(np.abs(lay.force))) for lay in self.layouts)
        low[self.index_offsets], high[self.index_offsets] = -peak, peak
        node_low = np.tile([*([PRESSURE_BOUNDS[0]] * 3), -1e7], self.n_nodes)
        node_high = np.tile([*([PRESSURE_BOUNDS[1]] * 3), 1e7], self.n_nodes)
        low[self.index_nodes], high[self.index_nodes] = node_low, node_high
        # Each run's first node keeps its simulated periodic state: the chamber pressures are
        # forgotten within the burn-in interval and the gas-volume level is invisible in the
        # force (V_g0 is large), so free they are null directions of the KKT system; a free
        # pilot pressure was driven below the accumulator stop, where its dynamics are stiff,
        # and IPOPT cycled. (Re-pinning them at the fitted parameters and solving again moved
        # the parameters by < 0.01 %.)
        pinned = self.first_node_indices()
        low[pinned] = high[pinned] = w0[pinned]
        self.pinned = np.flatnonzero(low == high)
        return low, high

    def gauss_newton_hessian(self) -> ca.Function:
        """Constant Hessian of the Lagrangian of the lifted problem: λ_f·diag(0, I_e)."""
        diagonal = np.zeros(self.n_w)
        diagonal[self.index_e] = 1.0
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.g.shape[0])
        hess = lam_f * ca.DM(ca.Sparsity.diag(self.n_w), diagonal)
        return ca.Function(
            "hess_gn", [self.w, ca.MX.sym("p", 0), lam_f, lam_g], [hess],
            ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"],
        )  # fmt: skip

    def first_node_indices(self) -> np.ndarray:
        """Positions in w of the pinned first-node states of every run."""
        n_x = self.model.n_states
        return np.array([
            self.index_nodes.start + lay.first_node * n_x + state
            for lay in self.layouts for state in PINNED_FIRST_NODE_STATES
        ])  # fmt: skip

    def initial_guess(self, simulate_run) -> np.ndarray:
        """Node states from simulating the start parameters through each measured input.

        ``simulate_run(run)`` returns a :class:`fdident.simulate.SimulationResult` with states.
        """
        w0 = np.zeros(self.n_w)
        nodes = np.zeros((self.model.n_states, self.n_nodes))
        L = self.samples_per_interval
        residual0 = []
        for run, lay in zip(self.runs, self.layouts, strict=True):
            result = simulate_run(run)
            if result.states is None:
                raise FitError(f"simulation of {run.name} returned no states")
            columns = np.minimum(np.arange(lay.n_nodes) * L, result.states.shape[1] - 1)
            nodes[:, lay.first_node : lay.first_node + lay.n_nodes] = result.states[:, columns]
            residual0.append(result.force[lay.residual_samples] - lay.force)
        w0[self.index_nodes] = nodes.ravel(order="F")
        residual0 = np.concatenate(residual0)
        if self.n_offsets:
            means = [float(np.mean(r)) for r in np.split(residual0, self._splits())]
            w0[self.index_offsets] = -np.array(means)
            residual0 = residual0 + np.repeat(w0[self.index_offsets], self._lengths())
        w0[self.index_e] = residual0 / self.force_scale
        return w0

    def _lengths(self) -> list[int]:
        return [len(lay.residual_samples) for lay in self.layouts]

    def _splits(self) -> list[int]:
        return list(np.cumsum(self._lengths())[:-1])
