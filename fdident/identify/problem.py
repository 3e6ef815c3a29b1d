"""The multiple-shooting least-squares problem over all runs of a data set at once.

Per run, shooting nodes every L samples carry the damper state as NLP variables;
each interval is integrated through the *measured* displacement (linear between
samples) and continuity constraints close the gaps. ``radau`` (default): a fixed-step
Radau IIA map per sample compiled to C, whose sensitivities (implicit-function theorem,
:mod:`fdident.identify.radau`) assemble the constraint Jacobian directly; ``cvodes``:
CVODES per interval, Jacobian by CasADi's forward sensitivities. The residuals are
lifted (Gauss-Newton in lifted form, see ``docs/model.md``): each residual e_k is an NLP
variable with

    (F_model(t_k) + offset_run − F_measured(t_k)) / force_scale − e_k = 0,

and the objective ½‖e‖² has the constant Hessian diag(0, I), so IPOPT needs one
forward Jacobian per iteration and no second derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

from fdident.errors import FitError
from fdident.identify.compile import compiled
from fdident.identify.radau import RadauStep
from fdident.identify.scaling import ParameterScaling
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES, ParameterSet
from fdident.simulate import SimulationSettings, filter_displacement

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
        :class:`fdident.identify.solve.FitSettings`.
    """

    def __init__(self, runs, start: ParameterSet, free: list[str], settings, progress=None):
        self.runs = list(runs)
        self._progress = progress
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

    def _parameters(self, theta) -> list:
        free_values = dict(zip(self.free, self.scaling.to_physical(theta), strict=True))
        return [free_values.get(k, self.start[k]) for k in NAMES]

    def parameter_vector(self, theta) -> ca.MX:
        """The full model parameter vector with the free entries taken from θ (symbolic)."""
        return ca.vertcat(*self._parameters(theta))

    def parameter_values(self, theta) -> np.ndarray:
        """The full model parameter vector at numeric θ."""
        return np.array(self._parameters(theta))

    def _cvodes_intervals(self) -> ca.Function:
        m, s, L = self.model, self.settings, self.samples_per_interval
        u = ca.SX.sym("u", 3)
        dae = {"x": m.state, "u": u, "p": m.p, "ode": u[2] * m.rhs(m.state, u[0], u[1], m.p)}
        # BDF orders above 2 are not A-stable; at order 3-5 CVODES failed its error test on the
        # lightly damped accumulator mode from IPOPT's node states.
        options = {"abstol": s.atol, "reltol": s.rtol, "max_num_steps": s.max_num_steps,
                   "max_order": 2}  # fmt: skip
        # Output grid 1..L, never t0 (CasADi issue 4383: wrong joint sensitivities with t0).
        grid = np.arange(1.0, L + 1.0)
        step = ca.integrator("interval", "cvodes", dae, 0.0, grid, options)
        # p (input 2) is shared by every interval: passed once, not repeated.
        return step.map("intervals", "thread", self.n_nodes, [2], [],
                        {"max_num_threads": s.threads})  # fmt: skip

    def _radau_intervals(self) -> ca.Function:
        """(nodes, S0, u, p) -> (states, sensitivities, Newton residuals) of every interval."""
        s = self.settings
        self.step = RadauStep(self.model, [NAMES.index(k) for k in self.free],
                              s.elements_per_sample, s.newton_iterations)  # fmt: skip
        step = self.step.sensitivity
        if s.compile:
            step = compiled(step, progress=self._progress)
        self._step_function = step
        interval = step.mapaccum("interval", self.samples_per_interval, [0, 1], [0, 1])
        return interval.map("intervals", "thread", self.n_nodes, [3], [],
                            {"max_num_threads": s.threads})  # fmt: skip

    def _build(self):
        n_x, L = self.model.n_states, self.samples_per_interval
        theta = ca.MX.sym("theta", self.n_free)
        offsets = ca.MX.sym("offset", self.n_offsets)
        nodes = ca.MX.sym("nodes", n_x, self.n_nodes)
        e = ca.MX.sym("e", self.n_residuals)
        p = self.parameter_vector(theta)

        if self.settings.integrator == "radau":
            self._intervals = self._radau_intervals()
            self._seed = np.tile(np.eye(n_x, self.step.n_directions), self.n_nodes)
            xf = self._intervals(nodes, ca.DM(self._seed), ca.DM(self.inputs), p)[0]
        else:
            self._intervals = self._cvodes_intervals()
            xf = self._intervals(x0=nodes, p=p, u=ca.DM(self.inputs))["xf"]  # (n_x, L·n_nodes)

        # Continuity: node j+1 of a run equals the end of interval j.
        self._pairs = np.array([lay.first_node + j for lay in self.layouts
                                for j in range(lay.n_nodes - 1)], dtype=int)  # fmt: skip
        self._pair_ends = self._pairs * L + L - 1
        continuity = ca.vec(nodes[:, list(self._pairs + 1)] - xf[:, list(self._pair_ends)])
        # Residual samples: state columns in xf, and which run each belongs to.
        self._residual_columns = np.concatenate(
            [lay.first_node * L + lay.residual_samples - 1 for lay in self.layouts]
        )
        self._residual_runs = np.repeat(np.arange(len(self.layouts)), self._lengths())
        states = xf[:, list(self._residual_columns)]
        force_map = self.model.force.map("forces", "serial", self.n_residuals, [1, 2, 3], [])
        force = force_map(states, 0, 0, p).T
        model_force = force + (offsets[list(self._residual_runs)] if self.n_offsets else 0)
        self._measured = np.concatenate([lay.force for lay in self.layouts])
        residual = (model_force - ca.DM(self._measured)) / self.force_scale - e

        self.w = ca.vertcat(theta, offsets, ca.vec(nodes), e)
        self.g = ca.vertcat(continuity, residual)
        self.n_continuity = n_x * len(self._pairs)
        self.f = 0.5 * ca.sumsqr(e)
        self.index_theta = slice(0, self.n_free)
        self.index_offsets = slice(self.n_free, self.n_free + self.n_offsets)
        start_nodes = self.n_free + self.n_offsets
        self.index_nodes = slice(start_nodes, start_nodes + n_x * self.n_nodes)
        self.index_e = slice(self.index_nodes.stop, self.index_nodes.stop + self.n_residuals)
        self.n_w = self.index_e.stop
        self.residual_function = ca.Function(
            "residual", [self.w], [model_force, ca.DM(self._measured)]
        )
        if self.settings.integrator == "radau":
            self._jacobian_pattern()

    # Constraint Jacobian from the Radau sensitivities ----------------------------------------

    def _jacobian_pattern(self):
        """Rows and columns of every Jacobian nonzero, in the order :meth:`evaluate` fills them."""
        n_x, L, n_f = self.model.n_states, self.samples_per_interval, self.n_free
        i_x, i_f = np.arange(n_x), np.arange(n_f)
        q = np.arange(len(self._pairs))
        node_col = self.index_nodes.start + n_x * self._pairs
        rows_c = n_x * q[:, None] + i_x  # (P, n_x)
        r = np.arange(self.n_residuals)
        row_r = self.n_continuity + r
        node_r = self.index_nodes.start + n_x * (self._residual_columns // L)
        blocks = [
            (rows_c, node_col[:, None] + n_x + i_x),  # +I on node j+1
            (rows_c[:, :, None] + 0 * i_x, node_col[:, None, None] + i_x + 0 * i_x[:, None]),
            (rows_c[:, :, None] + 0 * i_f, np.broadcast_to(i_f, (len(q), n_x, n_f))),
            (row_r[:, None] + 0 * i_f, np.broadcast_to(i_f, (len(r), n_f))),
            (row_r[:, None] + 0 * i_x, node_r[:, None] + i_x),
            (row_r, self.index_e.start + r),
        ]
        if self.n_offsets:
            blocks.append((row_r, self.index_offsets.start + self._residual_runs))
        rows = np.concatenate([np.broadcast_to(a, b.shape).ravel() for a, b in blocks])
        cols = np.concatenate([np.asarray(b).ravel() for _, b in blocks])
        self._order = np.lexsort((rows, cols))  # column-major (CSC) order
        colind = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=self.n_w))])
        self.jacobian_sparsity = ca.Sparsity(self.g.shape[0], self.n_w, colind.tolist(),
                                             rows[self._order].tolist())  # fmt: skip
        x, p = self.model.state, self.model.p
        force = self.model.force(x, 0, 0, p)
        free_index = [NAMES.index(k) for k in self.free]
        force_sens = ca.Function("force_sens", [x, p], [
            force, ca.jacobian(force, x), ca.jacobian(force, p)[:, free_index]
        ])  # fmt: skip
        self._force_sens = force_sens.map("forces", "serial", self.n_residuals, [1], [])

    def evaluate(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Constraints g(w), the Jacobian nonzeros (CSC order) and the largest Newton residual."""
        n_x, n_f = self.model.n_states, self.n_free
        theta = w[self.index_theta]
        p = self.parameter_values(theta)
        nodes = w[self.index_nodes].reshape(n_x, self.n_nodes, order="F")
        xf, sens, newton = self._intervals(nodes, self._seed, self.inputs, p)
        xf = np.asarray(xf)
        sens = np.asarray(sens).reshape(n_x, -1, n_x + n_f)  # (n_x, sample, direction)
        slope = self.scaling.derivative(theta)
        end_sens = sens[:, self._pair_ends, :].transpose(1, 0, 2)  # (P, n_x, dir)
        force, dfdx, dfdp = (np.asarray(a) for a in self._force_sens(
            xf[:, self._residual_columns], p))  # fmt: skip
        dfdx = dfdx.reshape(self.n_residuals, n_x)  # rows of the mapped (1 x n_x) blocks
        dfdp = dfdp.reshape(self.n_residuals, n_f)
        res_sens = sens[:, self._residual_columns, :]  # (n_x, R, dir)
        df = np.einsum("ri,ird->rd", dfdx, res_sens)
        scale = self.force_scale
        values = [
            np.ones((len(self._pairs), n_x)),
            -end_sens[:, :, :n_x],
            -end_sens[:, :, n_x:] * slope,
            (df[:, n_x:] + dfdp) * slope / scale,
            df[:, :n_x] / scale,
            -np.ones(self.n_residuals),
        ]
        if self.n_offsets:
            values.append(np.full(self.n_residuals, 1.0 / scale))
        values = np.concatenate([v.ravel() for v in values])[self._order]
        continuity = nodes[:, self._pairs + 1] - xf[:, self._pair_ends]
        offsets = w[self.index_offsets][self._residual_runs] if self.n_offsets else 0.0
        residual = (force.ravel() + offsets - self._measured) / scale - w[self.index_e]
        g = np.concatenate([continuity.ravel(order="F"), residual])
        return g, values, float(np.max(np.asarray(newton)))

    def jacobian(self, w: np.ndarray) -> sp.csc_matrix:
        """∂g/∂w at ``w`` as a sparse matrix."""
        if self.settings.integrator == "radau":
            _, values, _ = self.evaluate(w)
            sparsity = self.jacobian_sparsity
            return sp.csc_matrix((values, sparsity.row(), sparsity.colind()),
                                 shape=sparsity.shape)  # fmt: skip
        jac = ca.Function("jac_g", [self.w], [ca.jacobian(self.g, self.w)])(w)
        rows, cols = jac.sparsity().get_triplet()
        return sp.csc_matrix((np.asarray(jac.nonzeros()), (rows, cols)), shape=jac.shape)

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
        # and IPOPT cycled. The periodic state is that of the parameters simulated, so the fit
        # re-pins it at the fitted parameters and solves again (fdident.identify.solve).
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

    def initial_guess(self, simulate_run=None, theta=None) -> np.ndarray:
        """w from simulating the parameters θ (default: the start) through each measured input.

        ``simulate_run(run)`` returns a :class:`fdident.simulate.SimulationResult` with
        states at those parameters; without it the fit's own sample map simulates (``radau``
        only), so the continuity gaps start at zero.
        """
        theta = np.zeros(self.n_free) if theta is None else np.asarray(theta, dtype=float)
        w0 = np.zeros(self.n_w)
        w0[self.index_theta] = theta
        nodes = np.zeros((self.model.n_states, self.n_nodes))
        L = self.samples_per_interval
        if simulate_run is None:
            simulated = self.simulate(theta)
        else:
            simulated = []
            for run in self.runs:
                result = simulate_run(run)
                if result.states is None:
                    raise FitError(f"simulation of {run.name} returned no states")
                simulated.append((result.states, result.force))
        residual0 = []
        for (states, force), lay in zip(simulated, self.layouts, strict=True):
            columns = np.minimum(np.arange(lay.n_nodes) * L, states.shape[1] - 1)
            nodes[:, lay.first_node : lay.first_node + lay.n_nodes] = states[:, columns]
            residual0.append(force[lay.residual_samples] - lay.force)
        w0[self.index_nodes] = nodes.ravel(order="F")
        residual0 = np.concatenate(residual0)
        if self.n_offsets:
            means = [float(np.mean(r)) for r in np.split(residual0, self._splits())]
            w0[self.index_offsets] = -np.array(means)
            residual0 = residual0 + np.repeat(w0[self.index_offsets], self._lengths())
        w0[self.index_e] = residual0 / self.force_scale
        return w0

    def simulate(self, theta, steady_tolerance: float = SimulationSettings.steady_tolerance,
                 max_cycles: int = SimulationSettings.max_cycles) -> list:  # fmt: skip
        """(states, force [N]) of every run with the fit's sample map at the parameters θ.

        Each run starts from the periodic state of its first cycle: the cycle is repeated until
        both force peaks change by less than ``steady_tolerance`` [N]. Runs of equal length
        are simulated together, in parallel.
        """
        if self.settings.integrator != "radau":
            raise FitError("the sample-map simulation needs integrator: radau")
        p, L, n_x = self.parameter_values(theta), self.samples_per_interval, self.model.n_states
        state0 = self.model.initial_state(ParameterSet(dict(zip(NAMES, p, strict=True))))
        groups: dict[tuple[int, int], list[int]] = {}
        for index, (run, lay) in enumerate(zip(self.runs, self.layouts, strict=True)):
            t = np.asarray(run.time)
            n_cycle = max(int(np.searchsorted(t, t[0] + 1.0 / run.frequency)), 2)
            groups.setdefault((min(n_cycle, lay.n_nodes * L), lay.n_nodes), []).append(index)
        out = [None] * len(self.runs)
        for (n_cycle, n_nodes), members in groups.items():
            inputs = [self.inputs[:, self.layouts[i].first_node * L :][:, : n_nodes * L]
                      for i in members]  # fmt: skip
            x = np.tile(state0[:, None], len(members))
            cycle = self._group_map(n_cycle, len(members))
            cycle_inputs = np.hstack([u[:, :n_cycle] for u in inputs])
            previous = None
            for _ in range(max_cycles):
                states = np.asarray(cycle(x, self._zero_seed(len(members)), cycle_inputs, p)[0])
                force = self._forces(states, p).reshape(len(members), n_cycle)
                peaks = np.stack([force.max(axis=1), force.min(axis=1)])
                x = states.reshape(n_x, len(members), n_cycle)[:, :, -1]
                if previous is not None and np.all(np.abs(peaks - previous) < steady_tolerance):
                    break
                previous = peaks
            else:
                names = ", ".join(self.runs[i].name for i in members)
                raise FitError(f"{names}: the start did not settle within {max_cycles} cycles")
            record = self._group_map(n_nodes * L, len(members))
            states = np.asarray(record(x, self._zero_seed(len(members)), np.hstack(inputs), p)[0])
            states = states.reshape(n_x, len(members), n_nodes * L)
            for k, i in enumerate(members):
                run_states = np.hstack([x[:, k : k + 1], states[:, k, :]])
                out[i] = (run_states, self._forces(run_states, p))
        return out

    def _group_map(self, n_samples: int, n_runs: int) -> ca.Function:
        accumulated = self._step_function.mapaccum("record", n_samples, [0, 1], [0, 1])
        return accumulated.map("runs", "thread", n_runs, [3], [],
                               {"max_num_threads": self.settings.threads})  # fmt: skip

    def _zero_seed(self, n: int) -> np.ndarray:
        return np.zeros((self.model.n_states, self.step.n_directions * n))

    def _forces(self, states: np.ndarray, p: np.ndarray) -> np.ndarray:
        mapped = self.model.force.map(states.shape[1])
        return np.asarray(mapped(states, 0, 0, p)).ravel()

    def _lengths(self) -> list[int]:
        return [len(lay.residual_samples) for lay in self.layouts]

    def _splits(self) -> list[int]:
        return list(np.cumsum(self._lengths())[:-1])
