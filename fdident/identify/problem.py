"""The multiple-shooting least-squares problem over all runs of a data set at once.

Per run, shooting nodes every L samples carry the damper state as NLP variables;
each interval is integrated through the *measured* displacement (linear between
samples) and continuity constraints close the gaps. The integration is the converged
Radau IIA sample map of :mod:`fdident.identify.radau` (compiled C), whose sensitivities
(implicit-function theorem) assemble the constraint Jacobian directly. The residuals are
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
from fdident.identify.conditions import ParameterMapping, run_chains
from fdident.identify.radau import RadauMap
from fdident.identify.scaling import ParameterScaling
from fdident.model.damper import DamperModel, option_of
from fdident.parameters import NAMES, ParameterSet
from fdident.rig.conditioning import condition_run
from fdident.rig.signals import run_frequency
from fdident.simulate import SimulationSettings, sample_inputs

PRESSURE_BOUNDS = (1e-3, 60.0)  # node pressures [MPa]
PINNED_FIRST_NODE_STATES = (0, 1, 2, 3)  # every state of a run's first node
MIN_INTERVAL_SAMPLES = 20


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
    mapping
        :class:`fdident.identify.conditions.ParameterMapping` of shared, per-group and
        per-run values (default: every run with the same parameters, θ = ``free``); then
        ``free`` are the names of the fitted values (``A_BVO@click_12``).
    """

    def __init__(self, runs, start: ParameterSet, free: list[str], settings, progress=None,
                 mapping: ParameterMapping | None = None):  # fmt: skip
        self.runs = list(runs)
        self._progress = progress
        self.start = start
        self.mapping = mapping or ParameterMapping.plain([r.name for r in self.runs], start, free)
        self.free = list(self.mapping.labels)
        self.settings = settings
        self.model = DamperModel(settings.model_options)
        model_free = self.mapping.model_free
        unused = [k for k in model_free if k in self.model.options.unused_parameters()]
        if unused:
            raise FitError(
                f"free parameter(s) {unused} do not enter the model with these "
                f"options: each is a parameter of {option_of(unused[0])} only"
            )
        self.scaling = (ParameterScaling.build(self.free, start, settings.scaling)
                        if mapping is None else mapping.scaling(settings.scaling))  # fmt: skip
        self.n_free = len(self.free)
        self.n_offsets = len(self.runs) if settings.force_offset else 0
        self._layout()
        self._build()

    # Layout ---------------------------------------------------------------------------------

    def _layout(self):
        s = self.settings
        dts = np.concatenate([np.diff(r.time) for r in self.runs])
        # At least MIN_INTERVAL_SAMPLES per interval, whatever the sampling rate: the first
        # interval of each run is its burn-in, and at 100 Hz 20 ms would be two samples.
        self.samples_per_interval = max(MIN_INTERVAL_SAMPLES,
                                        int(round(s.interval / float(np.median(dts)))))  # fmt: skip
        L = self.samples_per_interval
        peak = max(float(np.max(np.abs(r.force))) for r in self.runs)
        self.force_scale = s.force_scale or max(1.0, 0.01 * peak)
        inputs, layouts, node = [], [], 0
        n_res = 0
        self.conditioning = {}  # run name -> InputConditioning (what drives the model)
        self._frequencies = []  # per run: the frequency its displacement shows [Hz]
        for run in self.runs:
            t = np.asarray(run.time)
            self.conditioning[run.name] = condition_run(run, s.input_cutoff)
            self._frequencies.append(run_frequency(run))
            n_intervals = int(np.ceil((len(t) - 1) / L))
            dt = np.diff(t)
            inputs.append(self.run_inputs(run))
            stride = 1
            if s.samples_per_cycle:
                per_cycle = 1.0 / (self._frequencies[-1] * float(np.median(dt)))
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
        # Per-run weights of the residuals (fdident.identify.weights; 1 = unweighted): every
        # residual row of a run, and its Jacobian row, is multiplied by its run's weight in
        # evaluate, single_shooting and initial_guess, and divided out in model_forces.
        self.row_weights = np.ones(n_res)
        self._last_values = None  # the last value-only evaluate: (w, inputs, weights), result

    def run_inputs(self, run, perturbation=None) -> np.ndarray:
        """The sample map's inputs of ``run`` driven by its conditioned displacement, plus
        ``perturbation`` [m] (a noise copy) low-passed as the displacement was, padded to
        whole shooting intervals."""
        t, L = np.asarray(run.time), self.samples_per_interval
        conditioned = self.conditioning[run.name]
        x = conditioned.displacement
        if perturbation is not None:
            x = x + conditioned.lowpass(t, np.asarray(perturbation, dtype=float))
        n_intervals = int(np.ceil((len(t) - 1) / L))
        u = sample_inputs(t, x)
        pad = n_intervals * L - u.shape[1]
        if pad:  # intervals of zero length change nothing
            u = np.hstack([u, np.tile(np.array([[x[-1]], [0], [0], [0], [0]]), pad)])
        return u

    def set_run_weights(self, weights) -> None:
        """Weight every residual of run i by ``weights[i]`` (> 0) in the least squares."""
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (len(self.layouts),) or not np.all(weights > 0):
            raise FitError(f"run weights must be {len(self.layouts)} positive numbers")
        self.row_weights = np.repeat(weights, self._lengths())

    @property
    def run_weights(self) -> np.ndarray:
        """The weight of each run's residuals."""
        first = np.r_[0, self._splits()].astype(int)
        return self.row_weights[first]

    # NLP ------------------------------------------------------------------------------------

    def _parameters(self, theta) -> list:
        free_values = dict(zip(self.free, self.scaling.to_physical(theta), strict=True))
        return [free_values.get(k, self.start[k]) for k in NAMES]

    def parameter_values(self, theta) -> np.ndarray:
        """The full model parameter vector at numeric θ (of every run; see
        :meth:`run_parameter_values` for a fit with conditions)."""
        if not self.mapping.is_plain:
            raise FitError("the runs have parameters of their own: use run_parameter_values")
        return np.array(self._parameters(theta))

    def run_parameter_values(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """The distinct model parameter vectors (n_distinct, n_parameters) at numeric θ, and
        the index of each run's (:class:`fdident.identify.conditions.ParameterMapping`)."""
        if self.mapping.is_plain:
            return self.parameter_values(theta)[None, :], np.zeros(len(self.runs), dtype=int)
        values = np.asarray(self.scaling.to_physical(theta), dtype=float)
        return self.mapping.distinct(self.mapping.vectors(values))

    def _build(self):
        n_x, L = self.model.n_states, self.samples_per_interval
        theta = ca.MX.sym("theta", self.n_free)
        offsets = ca.MX.sym("offset", self.n_offsets)
        nodes = ca.MX.sym("nodes", n_x, self.n_nodes)
        e = ca.MX.sym("e", self.n_residuals)
        s = self.settings
        self.map = RadauMap(self.model, self.mapping.model_free_index,
                            s.elements_per_sample, s.threads, self._progress)  # fmt: skip

        # Continuity: node j+1 of a run equals the end of interval j.
        self._pairs = np.array([lay.first_node + j for lay in self.layouts
                                for j in range(lay.n_nodes - 1)], dtype=int)  # fmt: skip
        self._pair_ends = self._pairs * L + L - 1
        # Residual samples: state columns of the integrated samples, and each one's run.
        self._residual_columns = np.concatenate(
            [lay.first_node * L + lay.residual_samples - 1 for lay in self.layouts]
        )
        self._residual_runs = np.repeat(np.arange(len(self.layouts)), self._lengths())
        self._measured = np.concatenate([lay.force for lay in self.layouts])

        self.w = ca.vertcat(theta, offsets, ca.vec(nodes), e)
        self.n_continuity = n_x * len(self._pairs)
        self.n_g = self.n_continuity + self.n_residuals
        self.index_theta = slice(0, self.n_free)
        self.index_offsets = slice(self.n_free, self.n_free + self.n_offsets)
        start_nodes = self.n_free + self.n_offsets
        self.index_nodes = slice(start_nodes, start_nodes + n_x * self.n_nodes)
        self.index_e = slice(self.index_nodes.stop, self.index_nodes.stop + self.n_residuals)
        self.n_w = self.index_e.stop
        self._jacobian_pattern()
        self.constraints = _Constraints(self)
        self.constraint_jacobian = _ConstraintJacobian(self)
        self.g = self.constraints(self.w)
        self.f = 0.5 * ca.sumsqr(e)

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
        self.jacobian_sparsity = ca.Sparsity(self.n_g, self.n_w, colind.tolist(),
                                             rows[self._order].tolist())  # fmt: skip
        x, v, p = self.model.state, self.model.velocity, self.model.p
        force = self.model.force(x, 0, v, p)
        free_index = self.mapping.model_free_index
        force_sens = ca.Function("force_sens", [x, v, p], [
            force, ca.jacobian(force, x), ca.jacobian(force, p)[:, free_index]
        ])  # fmt: skip
        self._force_sens_function = force_sens
        self._force_maps: dict[int, ca.Function] = {}
        self._force_sens_maps: dict[int, ca.Function] = {}

    def evaluate(self, w: np.ndarray, jacobian: bool = True):
        """Constraints g(w), the Jacobian nonzeros (CSC order; None without ``jacobian``) and
        the largest stage residual left by the sample map [MPa, cm³].

        The last value-only evaluation is kept: after a solve the Newton check and
        :meth:`model_forces` ask for the same point (one sample-map pass instead of two). It
        is used again only for an equal ``w`` with the same inputs and weights."""
        if not jacobian:
            last = self._last_values
            if (last is not None and last["inputs"] is self.inputs
                    and np.array_equal(last["w"], w)
                    and np.array_equal(last["weights"], self.row_weights)):  # fmt: skip
                return last["g"].copy(), None, last["newton"]
            g, _, newton = self._evaluate(w, False)
            self._last_values = {"w": np.array(w, dtype=float), "inputs": self.inputs,
                                 "weights": self.row_weights.copy(), "g": g.copy(),
                                 "newton": newton}  # fmt: skip
            return g, None, newton
        return self._evaluate(w, True)

    def _evaluate(self, w: np.ndarray, jacobian: bool):
        L = self.samples_per_interval
        n_x = self.model.n_states
        theta = w[self.index_theta]
        vectors, run_vector = self.run_parameter_values(theta)
        nodes = w[self.index_nodes].reshape(n_x, self.n_nodes, order="F")
        node_runs = np.repeat(np.arange(len(self.layouts)), [lay.n_nodes for lay in self.layouts])
        xf, sens, newton = run_chains(self.map, nodes, self.inputs, vectors, run_vector[node_runs],
                                      np.full(self.n_nodes, L), jacobian)  # fmt: skip
        p = self._column_parameters(vectors, run_vector, self._residual_runs)
        states = xf[:, self._residual_columns]
        offsets = w[self.index_offsets][self._residual_runs] if self.n_offsets else 0.0
        continuity = nodes[:, self._pairs + 1] - xf[:, self._pair_ends]
        weight = self.row_weights
        if not jacobian:
            force = self._forces(states, self._residual_velocity, p)
            residual = weight * (force + offsets - self._measured) / self.force_scale
            residual -= w[self.index_e]
            return np.concatenate([continuity.ravel(order="F"), residual]), None, newton.max()
        slope = self.scaling.derivative(theta)
        end_sens = sens[:, self._pair_ends, :].transpose(1, 0, 2)  # (P, n_x, dir)
        force, dfdx, dfdp = (
            np.asarray(a) for a in self._force_sensitivity(states, self._residual_velocity, p)
        )
        force = force.ravel()
        dfdx = dfdx.reshape(self.n_residuals, n_x)  # rows of the mapped (1 x n_x) blocks
        dfdp = dfdp.reshape(self.n_residuals, len(self.mapping.model_free))
        df = np.einsum("ri,ird->rd", dfdx, sens[:, self._residual_columns, :])
        scale = self.force_scale
        # The sensitivities are to the model's parameters; each goes to the fitted value that
        # sets it for the run of the row (ParameterMapping.expand; the plain fit: the same).
        pair_runs = node_runs[self._pairs]
        end_theta = self._expand(end_sens[:, :, n_x:], pair_runs)  # (P, n_x, n_free)
        values = [
            np.ones((len(self._pairs), n_x)),
            -end_sens[:, :, :n_x],
            -end_theta * slope,
            self.mapping.expand(df[:, n_x:] + dfdp, self._residual_runs)
            * slope
            * (weight / scale)[:, None],
            df[:, :n_x] * (weight / scale)[:, None],
            -np.ones(self.n_residuals),
        ]
        if self.n_offsets:
            values.append(weight / scale)
        values = np.concatenate([v.ravel() for v in values])[self._order]
        residual = weight * (force + offsets - self._measured) / scale - w[self.index_e]
        g = np.concatenate([continuity.ravel(order="F"), residual])
        return g, values, float(newton.max())

    def _expand(self, rows: np.ndarray, rows_run: np.ndarray) -> np.ndarray:
        """``rows`` (R, m, len(model_free)) of runs ``rows_run`` (R,) -> (R, m, n_free)."""
        n_rows, m, n_model = rows.shape
        flat = self.mapping.expand(rows.reshape(n_rows * m, n_model), np.repeat(rows_run, m))
        return flat.reshape(n_rows, m, self.n_free)

    def jacobian(self, w: np.ndarray) -> sp.csc_matrix:
        """∂g/∂w at ``w`` as a sparse matrix."""
        _, values, _ = self.evaluate(w)
        sparsity = self.jacobian_sparsity
        return sp.csc_matrix((values, sparsity.row(), sparsity.colind()), shape=sparsity.shape)

    def model_forces(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model force with its run's offset, and measured force, at the residual samples [N]."""
        g = self.evaluate(w, jacobian=False)[0]
        residual = (g[self.n_continuity :] + w[self.index_e]) / self.row_weights
        return self._measured + residual * self.force_scale, self._measured

    def single_shooting(self, theta, starts: np.ndarray, jacobian: bool = True):
        """Residuals (scaled and weighted, as ``e``, without offsets) of every run simulated
        in one piece from ``starts``, and with ``jacobian`` their derivative with respect to θ.

        ``starts`` (n_x, n_runs) are the runs' first-node states (the pinned ones). A run's
        force offset o [N] would add weight · o / ``force_scale`` to each of its residuals.
        """
        n_x, L = self.model.n_states, self.samples_per_interval
        vectors, run_vector = self.run_parameter_values(theta)
        lengths = [lay.n_nodes * L for lay in self.layouts]
        states, sens, _ = run_chains(self.map, starts, self.inputs, vectors, run_vector, lengths,
                                     jacobian)  # fmt: skip
        columns = self._residual_columns
        p = self._column_parameters(vectors, run_vector, self._residual_runs)
        force, dfdx, dfdp = (np.asarray(a) for a in self._force_sensitivity(
            states[:, columns], self._residual_velocity, p))  # fmt: skip
        weight = self.row_weights
        residual = weight * (force.ravel() - self._measured) / self.force_scale
        if not jacobian:
            return residual, None
        jac = np.einsum("ri,ird->rd", dfdx.reshape(-1, n_x), sens[:, columns, n_x:])
        jac += dfdp.reshape(-1, len(self.mapping.model_free))
        jac = self.mapping.expand(jac, self._residual_runs)
        jac *= (weight / self.force_scale)[:, None]
        return residual, jac * self.scaling.derivative(theta)

    @staticmethod
    def _column_parameters(vectors, run_vector, column_runs):
        """The parameters of samples of runs ``column_runs``: one vector, or one column each."""
        if len(vectors) == 1:
            return vectors[0]
        return np.ascontiguousarray(vectors[run_vector[column_runs]].T)

    def offsets_eliminated(self, theta, starts: np.ndarray, jacobian: bool = True):
        """:meth:`single_shooting` with each run's force offset at its optimum for θ.

        The offsets enter the residuals linearly, so the optimal one of a run is minus its
        mean residual, and removing each run's mean (the projection P) leaves residuals that
        depend on θ alone, with derivative P·∂r/∂θ (variable projection, Golub & Pereyra).
        Returns the projected residuals and their θ-Jacobian (None without ``jacobian``).
        """
        residual, jac = self.single_shooting(theta, starts, jacobian)
        return self.project(residual), None if jac is None else self.project(jac)

    def project(self, rows: np.ndarray) -> np.ndarray:
        """``rows`` (n_residuals, ...) with each run's mean removed (P; identity without
        offsets)."""
        return rows - self.run_means(rows)[self._residual_runs] if self.n_offsets else rows

    def run_means(self, rows: np.ndarray) -> np.ndarray:
        """Mean over each run's residual rows of ``rows`` (n_residuals, ...) -> (n_runs, ...)."""
        sums = np.add.reduceat(rows, np.r_[0, self._splits()].astype(int), axis=0)
        counts = np.asarray(self._lengths(), dtype=float)
        return sums / counts.reshape(-1, *([1] * (rows.ndim - 1)))

    def pinned_starts(self, w: np.ndarray) -> np.ndarray:
        """The runs' pinned first-node states in ``w``, (n_x, n_runs)."""
        return w[self.first_node_indices()].reshape(len(self.layouts), self.model.n_states).T

    @property
    def _residual_velocity(self) -> np.ndarray:
        """The velocity at each residual sample (the end of its interval) [m/s]: seal
        friction (ModelOptions.friction) makes the force depend on it, not only on the state."""
        return self.inputs[3, self._residual_columns]

    def _force_sensitivity(self, states, velocity, p):
        n = states.shape[1]
        mapped = self._force_sens_maps.get(n)
        if mapped is None:
            mapped = self._force_sens_maps[n] = self._force_sens_function.map(n)
        return mapped(states, np.atleast_2d(velocity), p)

    def bounds(self, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds; ``w0`` pins each run's first node (see below)."""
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

    def initial_guess(self, theta=None) -> np.ndarray:
        """w from simulating the parameters θ (default: the start) through each measured input
        with the fit's own sample map, so that the continuity gaps start at zero."""
        theta = np.zeros(self.n_free) if theta is None else np.asarray(theta, dtype=float)
        w0 = np.zeros(self.n_w)
        w0[self.index_theta] = theta
        nodes = np.zeros((self.model.n_states, self.n_nodes))
        L = self.samples_per_interval
        simulated = self.simulate(theta)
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
        w0[self.index_e] = self.row_weights * residual0 / self.force_scale
        return w0

    def simulate(self, theta, steady_tolerance: float = SimulationSettings.steady_tolerance,
                 max_cycles: int = SimulationSettings.max_cycles) -> list:  # fmt: skip
        """(states, force [N]) of every run with the fit's sample map at the parameters θ.

        Each run starts from the periodic state of its first cycle: the cycle is repeated from
        rest until both force peaks change by less than ``steady_tolerance`` [N]. Runs of
        equal length are simulated together, in parallel.
        """
        vectors, run_vector = self.run_parameter_values(theta)
        L = self.samples_per_interval
        lengths = np.array([lay.n_nodes * L for lay in self.layouts])
        first = np.concatenate([[0], np.cumsum(lengths)])
        # The first cycle as the displacement shows it (conditioning's measured frequency).
        cycle = np.array([
            min(max(int(np.searchsorted(run.time, run.time[0] + 1.0 / frequency)), 2), n)
            for run, frequency, n in zip(self.runs, self._frequencies, lengths, strict=True)
        ])  # fmt: skip
        x = np.column_stack([
            self.model.initial_state(ParameterSet(dict(zip(NAMES, vectors[v], strict=True))))
            for v in run_vector
        ])  # fmt: skip
        active, previous = np.arange(len(self.runs)), None
        for _ in range(max_cycles):
            inputs = np.hstack([self.inputs[:, first[i] : first[i] + cycle[i]] for i in active])
            states = run_chains(self.map, x[:, active], inputs, vectors, run_vector[active],
                                cycle[active], False)[0]  # fmt: skip
            ends = np.cumsum(cycle[active])
            x[:, active] = states[:, ends - 1]
            p = self._column_parameters(vectors, run_vector, np.repeat(active, cycle[active]))
            force = np.split(self._forces(states, inputs[3], p), ends[:-1])
            peaks = np.array([[f.max(), f.min()] for f in force])
            if previous is not None:
                settled = np.all(np.abs(peaks - previous) < steady_tolerance, axis=1)
                active, peaks = active[~settled], peaks[~settled]
                if not active.size:
                    break
            previous = peaks
        else:
            names = ", ".join(self.runs[i].name for i in active)
            raise FitError(f"{names}: the start did not settle within {max_cycles} cycles")
        states = run_chains(self.map, x, self.inputs, vectors, run_vector, lengths, False)[0]
        out = []
        for k in range(len(self.runs)):
            run_states = np.hstack([x[:, k : k + 1], states[:, first[k] : first[k + 1]]])
            velocity = np.r_[self.inputs[2, first[k]], self.inputs[3, first[k] : first[k + 1]]]
            out.append((run_states, self._forces(run_states, velocity, vectors[run_vector[k]])))
        return out

    def _forces(self, states: np.ndarray, velocity: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Force [N] at states (n_x, N) and the velocities [m/s] there (N,)."""
        n = states.shape[1]
        mapped = self._force_maps.get(n)
        if mapped is None:
            mapped = self._force_maps[n] = self.model.force.map(n)
        return np.asarray(mapped(states, 0, np.atleast_2d(velocity), p)).ravel()

    def _lengths(self) -> list[int]:
        return [len(lay.residual_samples) for lay in self.layouts]

    def _splits(self) -> list[int]:
        return list(np.cumsum(self._lengths())[:-1])


class _Constraints(ca.Callback):
    """g(w) of :class:`ShootingProblem` for IPOPT, through the value-only sample map."""

    def __init__(self, problem: ShootingProblem):
        ca.Callback.__init__(self)
        self.problem = problem
        self.construct("constraints", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.problem.n_w, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.problem.n_g, 1)

    def eval(self, arg):
        return [ca.DM(self.problem.evaluate(np.asarray(arg[0]).ravel(), jacobian=False)[0])]


class _ConstraintJacobian(ca.Callback):
    """g(w) and ∂g/∂w assembled from the sample-map sensitivities (IPOPT's ``jac_g``)."""

    def __init__(self, problem: ShootingProblem):
        ca.Callback.__init__(self)
        self.problem = problem
        self.construct("constraint_jacobian", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x", "p")[i]

    def get_name_out(self, i):
        return ("g", "jac_g_x")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.problem.n_w, 1) if i == 0 else ca.Sparsity(0, 1)

    def get_sparsity_out(self, i):
        if i == 0:
            return ca.Sparsity.dense(self.problem.n_g, 1)
        return self.problem.jacobian_sparsity

    def eval(self, arg):
        g, values, _ = self.problem.evaluate(np.asarray(arg[0]).ravel())
        return [ca.DM(g), ca.DM(self.problem.jacobian_sparsity, values)]
