"""Rig-test simulation: sine tests to periodic steady state and measured inputs.

By default both run compiled C with the fit's converged Radau IIA element (conservation
form, Newton to 1e-10): sine tests with the analytic sine at the stage times and the whole
cycle loop in C (:mod:`fdident.compiled`), measured inputs through the fit's own sample map
(:func:`fdident.integrate.elements.sample_element`), so a heatmap simulates the
discretisation the fit uses. CVODES or IDAS (``SimulationSettings.integrator``) remain as
references: built once per option set with the damper parameters as symbols, called once per
cycle (sine) or per chunk of samples (measured input) with grid output. Every setting lives
in one place, :class:`SimulationSettings`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields
from functools import cached_property

import casadi as ca
import numpy as np
import pandas as pd

from fdident.errors import ConfigError, SimulationError, StrokeError
from fdident.integrate.inputs import INPUTS, sample_inputs, unit_cycle
from fdident.integrate.radau import TOLERANCE as RADAU_TOLERANCE
from fdident.model.damper import DamperModel, stroke_limits
from fdident.parameters import ParameterSet
from fdident.plan import SineRun, TestPlan

#: ``radau`` (compiled, default) and the SUNDIALS references.
INTEGRATORS = ("radau", "cvodes", "idas")


@dataclass
class SimulationSettings:
    """Integrator and steady-state settings (one place for every tolerance).

    Attributes
    ----------
    integrator
        ``radau`` (default: compiled fixed-step Radau IIA, each element converged to
        1e-10), or the adaptive SUNDIALS references ``cvodes`` (BDF) and ``idas``.
    sine_stages
        ``radau``: stages of a sine test's Radau IIA elements: 2 (default: order 3,
        ``elements_per_point`` equal elements) or 3 (order 5, error-controlled elements,
        RADAU5's embedded estimate). On the Tab. 3 plan the order-5 elements were not
        cheaper at the same peak accuracy: the valves' opening points bound the element
        length whatever the order (README, "Performance") [-].
    sine_tolerance
        ``radau``, 3 stages: error allowed per element, relative; the absolute one is 1 % of
        it in the scaled states [MPa, cm³], the ratio of ``rtol``/``atol``. 3e-6 is the
        loosest of 1e-3 … 1e-7 whose peak error on the plan's representative runs stays
        within CVODES 1e-6's (1.7e-4 N against 1.6e-3 N; 1e-5 gave 3.3e-3 N) [-].
    sine_max_element
        ``radau``, 3 stages: longest element, in output intervals; the states at output points
        inside an element come from its collocation polynomial [-].
    elements_per_point
        ``radau``, 2 stages: Radau elements per output interval of a sine test
        (``points_per_cycle`` of them per cycle) [-].
    sample_element
        ``radau``: longest Radau element of a measured input [s]; a sample interval dt is
        split into ⌈0.99·dt / sample_element⌉ elements (3 at 1 kHz: peaks within 0.36 N of a
        CVODES 1e-10 reference over the Tab. 3 plan, 2 gave 0.70 N).
    threads
        ``radau``: threads a plan's sine tests are shared out on [-].
    rtol, atol
        ``cvodes``/``idas``: relative and absolute tolerance; atol applies to scaled states
        [MPa, cm³]. 1e-6 / 1e-8 agreed with a 1e-8 / 1e-10 reference within 0.1 N.
    max_num_steps
        Step cap of one integrator call, so a bad parameter set fails instead of hanging.
    points_per_cycle
        Output points per cycle of a sine test [-].
    steady_tolerance
        Periodic steady state: change of both peak forces between consecutive cycles [N].
    max_cycles
        Give up settling after this many cycles [-].
    chunk_samples
        Samples per integrator call for measured inputs [-].
    """

    integrator: str = "radau"
    sine_stages: int = 2
    sine_tolerance: float = 3e-6
    sine_max_element: float = 16.0
    elements_per_point: int = 2
    sample_element: float = 1.0 / 3000.0
    threads: int = 2
    rtol: float = 1e-6
    atol: float = 1e-8
    max_num_steps: int = 50_000
    points_per_cycle: int = 400
    steady_tolerance: float = 0.5
    max_cycles: int = 60
    chunk_samples: int = 500

    def validate(self) -> SimulationSettings:
        if self.integrator not in INTEGRATORS:
            raise ConfigError(
                f"integrator {self.integrator!r} is not one of {', '.join(INTEGRATORS)}"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "integrator" and not value > 0:
                raise ConfigError(f"setting {f.name}={value!r} must be positive")
        if self.sine_stages not in (2, 3):
            raise ConfigError(f"sine_stages must be 2 or 3, got {self.sine_stages!r}")
        if self.points_per_cycle < 8:
            raise ConfigError("points_per_cycle must be at least 8")
        return self

    def integrator_options(self) -> dict:
        return {
            "abstol": self.atol,
            "reltol": self.rtol,
            "max_num_steps": int(self.max_num_steps),
        }


@dataclass
class SimulationResult:
    """Time series of one simulated run (SI, rebound positive)."""

    time: np.ndarray  # [s]
    displacement: np.ndarray  # [m]
    velocity: np.ndarray  # [m/s]
    force: np.ndarray  # [N]
    rebound_pressure: np.ndarray  # [Pa]
    compression_pressure: np.ndarray  # [Pa]
    pilot_pressure: np.ndarray  # [Pa]
    gas_pressure: np.ndarray  # [Pa]
    fd_opening: np.ndarray  # [-]
    final_state: np.ndarray = field(repr=False)
    states: np.ndarray | None = field(default=None, repr=False)  # (n_states, N), scaled
    frequency: float | None = None  # [Hz]
    cycles: int = 0  # cycles simulated to reach steady state (sine tests)
    settled: bool = True

    @property
    def peak_rebound_force(self) -> float:
        """Largest rebound (tension) force [N]."""
        return float(np.max(self.force))

    @property
    def peak_compression_force(self) -> float:
        """Largest compression force, as a positive magnitude [N]."""
        return float(-np.min(self.force))

    COLUMNS = {
        "time [s]": ("time", 1.0),
        "displacement [mm]": ("displacement", 1e3),
        "velocity [m/s]": ("velocity", 1.0),
        "force [N]": ("force", 1.0),
        "rebound_pressure [MPa]": ("rebound_pressure", 1e-6),
        "compression_pressure [MPa]": ("compression_pressure", 1e-6),
        "pilot_pressure [MPa]": ("pilot_pressure", 1e-6),
        "gas_pressure [MPa]": ("gas_pressure", 1e-6),
        "fd_opening [-]": ("fd_opening", 1.0),
    }

    def to_frame(self) -> pd.DataFrame:
        """The traces as a table with units in the column names."""
        return pd.DataFrame(
            {col: getattr(self, name) * scale for col, (name, scale) in self.COLUMNS.items()}
        )


def filter_displacement(time: np.ndarray, x: np.ndarray, cutoff: float | None) -> np.ndarray:
    """Zero-phase low-pass of a measured displacement before it drives the model.

    The input conditioning's fixed cutoff (:func:`fdident.rig.conditioning.fixed_lowpass`):
    a 4th-order Butterworth applied forwards and backwards, so no phase lag; the cutoff [Hz]
    is capped at 0.4× the sampling rate. ``None`` or 0 returns ``x`` unchanged. Sensor noise
    differentiated at the sampling rate would otherwise be a real, large velocity input to the
    stiff hydraulic model.
    """
    from fdident.rig.conditioning import fixed_lowpass

    return fixed_lowpass(time, x, cutoff)


def cycle_samples(time: np.ndarray, frequency: float) -> int:
    """Sample intervals of a record's first cycle (at least 2, at most the record's own):
    what its pre-roll repeats."""
    return min(max(int(np.searchsorted(time, time[0] + 1.0 / frequency)), 2), time.size - 1)


class Simulator:
    """Simulates rig tests of one damper model; integrators are built once and reused.

    Parameters
    ----------
    options
        Model options (:class:`fdident.model.damper.ModelOptions` or mapping).
    settings
        :class:`SimulationSettings`.
    """

    def __init__(self, options=None, settings: SimulationSettings | None = None):
        self.model = DamperModel(options)
        self.settings = (settings or SimulationSettings()).validate()

    @property
    def options(self):
        return self.model.options

    # Integrators, built once ----------------------------------------------------------------

    @cached_property
    def _compiled(self) -> bool:
        """Whether the compiled Radau maps are used (``radau`` and a working C compiler)."""
        from fdident.integrate.build import c_compiler

        if self.settings.integrator != "radau":
            return False
        if c_compiler() is None:
            message = (
                "no C compiler found (set $CC, or install cc, gcc or clang): simulating with CVODES"
            )
            warnings.warn(message, RuntimeWarning, stacklevel=3)
            return False
        return True

    @cached_property
    def _sine_map(self):
        """Sine tests to steady state in C (:class:`fdident.compiled.SineMap`)."""
        from fdident.compiled import SineMap

        s = self.settings
        elements = s.elements_per_point if s.sine_stages == 2 else 1
        return SineMap(self.model, elements=elements, threads=s.threads, stages=s.sine_stages)

    @cached_property
    def _sample_maps(self) -> dict:
        """Measured records through the fit's sample map in C, by elements per sample."""
        return {}

    def _sample_map(self, dt: float):
        """The compiled map for records sampled every ``dt`` [s] (built once per element count)."""
        from fdident.compiled import SampleMap

        # 1 % slack: a sampling rate a little below 3 kHz still gets one element per sample.
        elements = max(1, math.ceil(0.99 * dt / self.settings.sample_element))
        if elements not in self._sample_maps:
            self._sample_maps[elements] = SampleMap(self.model, elements=elements)
        return self._sample_maps[elements]

    @property
    def _sundials(self) -> str:
        """The SUNDIALS integrator of the reference path."""
        return "cvodes" if self.settings.integrator == "radau" else self.settings.integrator

    @cached_property
    def _sine_integrator(self) -> ca.Function:
        """One cycle of a sine test in normalised time τ = f·t ∈ [0, 1]."""
        m = self.model
        tau = ca.SX.sym("tau")
        amplitude, frequency = ca.SX.sym("amplitude"), ca.SX.sym("frequency")
        phase = 2 * math.pi * tau
        x = amplitude * ca.sin(phase)
        v = 2 * math.pi * frequency * amplitude * ca.cos(phase)
        ode = m.rhs(m.state, x, v, m.p) / frequency
        dae = {"x": m.state, "t": tau, "p": ca.vertcat(m.p, amplitude, frequency), "ode": ode}
        grid = np.arange(1, self.settings.points_per_cycle + 1) / self.settings.points_per_cycle
        return ca.integrator(
            "sine_cycle", self._sundials, dae, 0.0, grid,
            self.settings.integrator_options(),
        )  # fmt: skip

    @cached_property
    def _sample_integrator(self) -> ca.Function:
        """A chunk of samples; u = the sample inputs (``fdident.integrate.inputs.INPUTS``) and
        the sample's index in the chunk, so that τ = t − index ∈ [0, 1] within each sample.

        Time is counted in samples, so dt may vary from sample to sample; a padded
        interval has dt = 0 and changes nothing. The velocity is that of the sample's cubic
        Hermite interpolant at τ, as in the fit's map.
        """
        m = self.model
        u, t = ca.SX.sym("u", len(INPUTS) + 1), ca.SX.sym("t")
        x_mid, v_mean, v_start, v_end, dt, index = (u[i] for i in range(len(INPUTS) + 1))
        tau = t - index
        v = (v_mean * 6 * tau * (1 - tau) + v_start * (1 - 4 * tau + 3 * tau**2)
             + v_end * (3 * tau**2 - 2 * tau))  # fmt: skip
        ode = dt * m.rhs(m.state, x_mid, v, m.p)
        dae = {"x": m.state, "t": t, "u": u, "p": m.p, "ode": ode}
        grid = np.arange(1, self.settings.chunk_samples + 1, dtype=float)
        # The input jumps at every sample; BDF orders above 2 (not A-stable) then failed their
        # error test on the lightly damped accumulator mode with noisy measured input.
        options = {**self.settings.integrator_options(), "max_order": 2}
        return ca.integrator(
            "sample_chunk", self._sundials, dae, 0.0, grid, options
        )  # fmt: skip

    # Sine tests ----------------------------------------------------------------------------

    def check_stroke(self, params: ParameterSet, x_min: float, x_max: float, what: str) -> None:
        """Refuse an input that leaves the usable stroke (chamber volumes would reach zero)."""
        low, high = stroke_limits(params)
        if x_min <= low or x_max >= high:
            raise StrokeError(
                f"{what} spans {x_min * 1e3:.1f} to {x_max * 1e3:.1f} mm, beyond the usable "
                f"stroke {low * 1e3:.1f} to {high * 1e3:.1f} mm (chamber volume would reach zero)"
            )

    def run_sine(
        self, params: ParameterSet, frequency: float, peak_velocity: float
    ) -> SimulationResult:
        """Simulate x = a·sin(2πft), a = v/(2πf), from rest to periodic steady state.

        Returns the last (settled) cycle, closed: N+1 points from its start to its end.

        Raises
        ------
        StrokeError
            If the amplitude exceeds the usable stroke.
        SimulationError
            If the integration fails or the peaks do not settle within ``max_cycles``.
        """
        run = self._sine_run(params, frequency, peak_velocity)
        if self._compiled:
            return self._compiled_sines(params, [run])[0]
        return self._sundials_sine(params, run)

    def run_plan(self, params: ParameterSet, plan: TestPlan, progress=None) -> list[PlanRun]:
        """Every run of a plan; runs beyond the stroke are returned as skipped with the reason."""
        within, skipped = [], {}
        for index, run in enumerate(plan.runs):
            try:
                self._sine_run(params, run.frequency, run.peak_velocity)
                within.append(index)
            except StrokeError as exc:
                skipped[index] = f"skipped: {exc.message}"
        if self._compiled:  # all at once, shared out on threads
            simulated = dict(zip(within, self._compiled_sines(
                params, [plan.runs[i] for i in within]), strict=True))  # fmt: skip
        else:
            simulated = {}
        results = []
        for index, run in enumerate(plan.runs):
            if index in skipped:
                results.append(PlanRun(run, None, skipped[index]))
            else:
                result = simulated.get(index) or self._sundials_sine(params, run)
                results.append(PlanRun(run, result, "ok"))
            if progress is not None:
                progress(index + 1, len(plan.runs), run, results[-1].status)
        return results

    def _sine_run(self, params: ParameterSet, frequency: float, peak_velocity: float) -> SineRun:
        """The checked sine test: positive frequency and velocity, amplitude within stroke."""
        run = SineRun(float(frequency), float(peak_velocity))
        if not (run.frequency > 0 and run.peak_velocity > 0):
            raise ConfigError(f"frequency and peak velocity must be positive ({run.name})")
        self.check_stroke(params, -run.amplitude, run.amplitude, f"sine test {run.name}")
        return run

    def _cycle_grid(self, run: SineRun):
        """Normalised time τ, displacement and velocity on the output grid of one cycle."""
        tau, sin, cos = unit_cycle(self.settings.points_per_cycle)
        x = run.amplitude * sin
        v = 2 * np.pi * run.frequency * run.amplitude * cos
        return tau, x, v

    def _compiled_sines(self, params: ParameterSet, runs: list[SineRun]) -> list[SimulationResult]:
        """Sine tests (checked) to steady state through :class:`fdident.sine_map.SineMap`."""
        s, p = self.settings, params.vector()
        start = np.tile(self.model.initial_state(params)[:, None], len(runs))
        out = self._sine_map.run([r.amplitude for r in runs], [r.frequency for r in runs],
                                 start, p, s.points_per_cycle, s.max_cycles,
                                 s.steady_tolerance, s.sine_tolerance,
                                 0.01 * s.sine_tolerance,
                                 s.sine_max_element / s.points_per_cycle,
                                 outputs=True)  # fmt: skip
        results = []
        for k, run in enumerate(runs):
            if not out.residual[k] <= RADAU_TOLERANCE:
                raise SimulationError(
                    f"integration failed in {run.name}: a Radau element did not converge in "
                    f"cycle {out.cycles[k]} (residual {out.residual[k]:.2g})"
                )
            if not out.change[k] < s.steady_tolerance:
                raise SimulationError(
                    f"{run.name} did not settle within {s.max_cycles} cycles "
                    f"(peak change {out.change[k]:.2f} N)"
                )
            tau, x, v = self._cycle_grid(run)
            states = out.states[k]
            y = out.outputs[k]
            time = (out.cycles[k] - 1 + tau) / run.frequency
            results.append(self._result(time, x, v, y, states[:, -1], frequency=run.frequency,
                                        cycles=int(out.cycles[k]), states=states))  # fmt: skip
        return results

    def _sundials_sine(self, params: ParameterSet, run: SineRun) -> SimulationResult:
        """A checked sine test to steady state, one CVODES/IDAS call per cycle."""
        s = self.settings
        p = params.vector()
        integrator_p = [*p, run.amplitude, run.frequency]
        state = self.model.initial_state(params)
        tau, x, v = self._cycle_grid(run)
        previous = None
        cycle = 0
        for cycle in range(1, s.max_cycles + 1):  # noqa: B007 (cycle is used after the loop)
            try:
                xf = np.asarray(self._sine_integrator(x0=state, p=integrator_p)["xf"])
            except RuntimeError as exc:
                raise SimulationError(f"integrator failed in {run.name}: {exc}") from None
            states = np.hstack([state[:, None], xf])
            y = self.model.evaluate_outputs(states, x, v, p)
            peaks = np.array([y["force"].max(), y["force"].min()])
            state = xf[:, -1]
            if previous is not None and np.all(np.abs(peaks - previous) < s.steady_tolerance):
                break
            previous = peaks
        else:
            raise SimulationError(
                f"{run.name} did not settle within {s.max_cycles} cycles "
                f"(peak change {np.abs(peaks - previous).max():.2f} N)"
            )
        time = (cycle - 1 + tau) / run.frequency
        return self._result(
            time, x, v, y, state, frequency=run.frequency, cycles=cycle, states=states
        )

    # Measured inputs -----------------------------------------------------------------------

    def run_measured(
        self,
        params: ParameterSet,
        time: np.ndarray,
        displacement: np.ndarray,
        frequency: float | None = None,
        initial_state: np.ndarray | None = None,
        input_cutoff: float | None = None,
    ) -> SimulationResult:
        """Simulate a measured displacement record x(t) [s, m].

        The displacement is interpolated linearly between samples, so the velocity is
        constant over each sample interval. If ``frequency`` [Hz] is given, the first
        cycle of the record is repeated until the peak forces settle (periodic
        pre-roll), so the record starts from the periodic state rather than from rest.
        ``input_cutoff`` [Hz] low-passes the displacement first (:func:`filter_displacement`).
        """
        time = np.asarray(time, dtype=float)
        x = filter_displacement(time, np.asarray(displacement, dtype=float), input_cutoff)
        if time.ndim != 1 or time.shape != x.shape or time.size < 2:
            raise SimulationError("time and displacement must be 1-D arrays of equal length >= 2")
        dt = np.diff(time)
        if not np.all(dt > 0):
            raise SimulationError("time must be strictly increasing")
        self.check_stroke(params, float(x.min()), float(x.max()), "measured displacement")
        p = params.vector()
        inputs = sample_inputs(time, x)
        state = self.model.initial_state(params) if initial_state is None else initial_state
        v = np.gradient(x, time)
        if self._compiled:
            sample_map = self._sample_map(float(np.median(dt)))
            states = self._compiled_record(sample_map, state, inputs, time, frequency, p)
            y = sample_map.outputs(states, x, v, p)
        else:
            if frequency is not None:
                state = self._preroll(state, inputs, time, frequency, p)
            states = np.hstack([state[:, None], self._integrate_samples(state, inputs, p)])
            y = self.model.evaluate_outputs(states, x, v, p)
        return self._result(time, x, v, y, states[:, -1], frequency=frequency, states=states)

    def _compiled_record(self, sample_map, state, inputs, time, frequency, p) -> np.ndarray:
        """States at every sample: pre-roll and record in C (``compiled.SampleMap``)."""
        s = self.settings
        n_cycle = 0 if frequency is None else cycle_samples(time, frequency)
        out = sample_map.run(state, inputs, p, n_cycle, s.max_cycles, s.steady_tolerance)
        if not out.preroll_residual <= RADAU_TOLERANCE:
            raise SimulationError(f"integration failed in the pre-roll: a Radau element did not "
                                  f"converge (residual {out.preroll_residual:.2g})")  # fmt: skip
        if not out.change < s.steady_tolerance:
            raise SimulationError(f"pre-roll did not settle within {s.max_cycles} cycles")
        failed = np.flatnonzero(~(out.residual <= RADAU_TOLERANCE))
        if failed.size:  # the run stopped there
            raise SimulationError(
                f"integration failed at sample {failed[0]}: a Radau element did not converge "
                f"(residual {out.residual[failed[0]]:.2g})"
            )
        return np.hstack([out.start[:, None], out.states])

    def _integrate_samples(self, state, inputs, p) -> np.ndarray:
        """States after each sample interval, (n_states, n_intervals)."""
        chunk = self.settings.chunk_samples
        n = inputs.shape[1]
        out = np.empty((self.model.n_states, n))
        for start in range(0, n, chunk):
            u = inputs[:, start : start + chunk]
            width = u.shape[1]
            if width < chunk:  # pad with zero-length intervals
                pad = np.zeros((len(INPUTS), chunk - width))
                pad[0] = u[0, -1]
                u = np.hstack([u, pad])
            u = np.vstack([u, np.arange(chunk)])
            try:
                xf = np.asarray(self._sample_integrator(x0=state, p=p, u=u)["xf"])
            except RuntimeError as exc:
                raise SimulationError(f"integrator failed at sample {start}: {exc}") from None
            out[:, start : start + width] = xf[:, :width]
            state = xf[:, width - 1]
        return out

    def _preroll(self, state, inputs, time, frequency, p) -> np.ndarray:
        n_cycle = cycle_samples(time, frequency)
        cycle_inputs = inputs[:, :n_cycle]
        previous = None
        for _ in range(self.settings.max_cycles):
            states = self._integrate_samples(state, cycle_inputs, p)
            force = np.asarray(
                self.model.force.map(states.shape[1])(
                    states, cycle_inputs[0:1], cycle_inputs[3:4], p
                )
            ).ravel()
            peaks = np.array([force.max(), force.min()])
            state = states[:, -1]
            if previous is not None and np.all(
                np.abs(peaks - previous) < self.settings.steady_tolerance
            ):
                return state
            previous = peaks
        raise SimulationError(f"pre-roll did not settle within {self.settings.max_cycles} cycles")

    def _result(self, time, x, v, y, final_state, **extra) -> SimulationResult:
        return SimulationResult(
            time=time,
            displacement=x,
            velocity=v,
            force=y["force"],
            rebound_pressure=y["rebound_pressure"],
            compression_pressure=y["compression_pressure"],
            pilot_pressure=y["pilot_pressure"],
            gas_pressure=y["gas_pressure"],
            fd_opening=y["fd_opening"],
            final_state=np.asarray(final_state, dtype=float),
            **extra,
        )


@dataclass
class PlanRun:
    """A plan entry with its result (``None`` when skipped) and status text."""

    run: SineRun
    result: SimulationResult | None
    status: str


def peaks_table(results: list[PlanRun]) -> pd.DataFrame:
    """One row per run: frequency, peak velocity, amplitude, peak forces, status."""
    rows = []
    for entry in results:
        r = entry.result
        rows.append(
            {
                "frequency [Hz]": entry.run.frequency,
                "peak_velocity [m/s]": entry.run.peak_velocity,
                "amplitude [mm]": entry.run.amplitude * 1e3,
                "rebound_force [N]": r.peak_rebound_force if r else np.nan,
                "compression_force [N]": r.peak_compression_force if r else np.nan,
                "cycles": r.cycles if r else 0,
                "status": entry.status,
            }
        )
    return pd.DataFrame(rows)
