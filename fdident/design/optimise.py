"""The design orchestrator: damper, free parameters, rig limits -> the N next rig tests.

Every candidate test (and every run of the existing data and of the comparison plan) is an
independent task, evaluated through :func:`fdident.parallel.run_tasks` (serially, on local
processes or on a Dask cluster: the same numbers either way); then the exchange algorithm
chooses among the candidates within the force limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fdident.design.candidates import Candidate, RigLimits, candidate_tests
from fdident.design.exchange import Criterion, ExchangeResult, exchange, prior_information
from fdident.design.information import (
    NoiseModel,
    Sampling,
    SineInformation,
    SineTask,
    recorded_information,
    sine_information,
)
from fdident.errors import ConfigError, FdidentError
from fdident.identify.scaling import ParameterScaling
from fdident.parallel import run_tasks
from fdident.parameters import ParameterSet


@dataclass(frozen=True)
class Test:
    """A sine test with its information as recorded (candidate, existing run or plan run)."""

    name: str
    frequency: float  # [Hz]
    peak_velocity: float  # [m/s]
    amplitude: float  # [m]
    amplitude_limited: bool
    info: SineInformation | None  # None: could not be evaluated (see ``status``)
    residual_samples: int
    sigma: float  # [N]
    status: str  # "ok", "above the force limit ...", "not evaluated: ..."

    @property
    def information(self) -> np.ndarray:
        """Fisher information [θ⁻²] (zero when not evaluated)."""
        if self.info is None:
            raise ValueError(f"{self.name} was not evaluated")
        return recorded_information(self.info, self.residual_samples, self.sigma)


@dataclass
class PlanSummary:
    """Predicted standard errors of one set of tests."""

    label: str
    runs: int
    se_theta: np.ndarray  # scaled (ln) units
    se: np.ndarray  # physical units [SI]
    criterion: float
    recorded_seconds: float


@dataclass
class Design:
    """The outcome of :func:`design_tests`."""

    params: ParameterSet
    free: list[str]
    criterion: Criterion
    limits: RigLimits
    sampling: Sampling
    noise: NoiseModel
    candidates: list[Test]
    chosen: list[Test]
    existing: list[Test]
    compare: list[Test]
    compare_name: str | None
    result: ExchangeResult
    scaling: ParameterScaling
    summaries: list[PlanSummary] = field(default_factory=list)
    sensitivity: np.ndarray | None = None  # tr(C_design M_j) per candidate (the plot's sizes)
    #: Parameter key -> (lowest, highest) SI value over the existing runs where their own
    #: conditions set it apart from the design point (empty: every run at the design point).
    existing_conditions: dict[str, tuple[float, float]] = field(default_factory=dict)

    def summary(self, label: str) -> PlanSummary:
        return next(s for s in self.summaries if s.label == label)


def _evaluate(task: SineTask):
    """``sine_information`` that returns a failure as text (the plan goes on without it)."""
    try:
        return sine_information(task)
    except FdidentError as exc:
        return f"not evaluated: {exc}"


def design_tests(
    params: ParameterSet,
    free: list[str],
    n_runs: int,
    limits: RigLimits,
    criterion: Criterion,
    *,
    damper_stroke: float,
    settings=None,
    sample_rate: float | None = None,
    cycles: float | None = None,
    noise: NoiseModel | None = None,
    existing=None,
    existing_parameters: dict[str, ParameterSet] | None = None,
    compare=None,
    workers: int = 1,
    scheduler=None,
    progress=None,
) -> Design:
    """Choose the ``n_runs`` candidate tests that minimise the criterion.

    Parameters
    ----------
    params
        The damper as currently known (e.g. a ``fitted.yaml``): the design point.
    free
        Parameters the next fit will estimate.
    n_runs
        Tests to choose (≥ 1).
    limits
        Rig limits and candidate grid.
    criterion
        :class:`fdident.design.exchange.Criterion`.
    damper_stroke
        The damper's usable displacement amplitude [m].
    settings
        :class:`fdident.identify.solve.FitSettings` of the fit that will follow (model
        options, scaling, force offsets, burn-in interval, residual stride, Radau elements).
    sample_rate, cycles
        How a new test is recorded [Hz, -] (default: as the existing data, else 1 kHz and
        2 cycles, as ``fdident synth``).
    noise
        Noise model of a new test (default: estimated from ``existing``, else 1 % + 1 N).
    existing
        :class:`fdident.rig.Traces` already measured: its information is added first.
    existing_parameters
        Run name -> the parameter set the existing run was measured with (its conditions,
        ``conditions.csv``); default: every existing run at ``params``. The free parameters
        must be the same in each (only fixed ones may differ).
    compare
        A :class:`fdident.plan.TestPlan` to predict for comparison (Tab. 3).
    workers, scheduler
        How the tasks run (:func:`fdident.parallel.run_tasks`).
    progress
        ``progress(done, total)`` per evaluated test.
    """
    if int(n_runs) != n_runs or n_runs < 1:
        raise ConfigError(f"the number of runs must be a positive integer, got {n_runs}",
                          location="--runs")  # fmt: skip
    from fdident.identify.solve import FitSettings

    settings = (settings or FitSettings()).validate()
    existing_runs = list(existing) if existing is not None else []
    sampling = _sampling_of(existing_runs, settings, sample_rate, cycles)
    candidates = candidate_tests(limits, damper_stroke)
    compare_runs = [] if compare is None else [
        r for r in compare.runs if r.amplitude < damper_stroke  # the damper's own stroke only
    ]  # fmt: skip
    base_task = {
        "parameters": tuple(params.vector()), "free": tuple(free),
        "options": tuple(sorted(settings.model_options.items())), "scaling": settings.scaling,
        "force_offset": settings.force_offset, "elements": settings.elements_per_sample,
    }  # fmt: skip
    tasks = [SineTask(c.frequency, c.amplitude, sampling.cycle_samples(c.frequency), **base_task)
             for c in candidates]  # fmt: skip
    existing_sampling = [_run_sampling(run, sampling) for run in existing_runs]
    for run, s in zip(existing_runs, existing_sampling, strict=True):
        own = dict(base_task)
        if existing_parameters is not None:
            run_params = existing_parameters[run.name]
            _check_shared_free(run.name, run_params, params, free)
            own["parameters"] = tuple(run_params.vector())
        tasks.append(SineTask(run.frequency, run.amplitude, s.cycle_samples(run.frequency),
                              **own))  # fmt: skip
    tasks += [SineTask(r.frequency, r.amplitude, sampling.cycle_samples(r.frequency), **base_task)
              for r in compare_runs]  # fmt: skip
    report = None if progress is None else (lambda done, total, index, result:
                                            progress(done, total))  # fmt: skip
    results = run_tasks(_evaluate, tasks, workers=workers, scheduler=scheduler, progress=report)
    n_c, n_e = len(candidates), len(existing_runs)
    cand_results = results[:n_c]
    existing_results = results[n_c : n_c + n_e]
    compare_results = results[n_c + n_e :]

    existing_tests = _existing_tests(existing_runs, existing_results, existing_sampling)
    if noise is None:
        noise = (NoiseModel.from_runs([t.info.peak_force for t in existing_tests],
                                      [t.sigma for t in existing_tests])
                 if existing_tests else NoiseModel())  # fmt: skip
    cand_tests = [_candidate_test(c, r, sampling, noise, limits) for c, r
                  in zip(candidates, cand_results, strict=True)]  # fmt: skip
    compare_tests = [
        _candidate_test(Candidate(r.frequency, r.peak_velocity), res, sampling, noise, None)
        for r, res in zip(compare_runs, compare_results, strict=True)
    ]
    feasible = [t for t in cand_tests if t.status == "ok"]
    if not feasible:
        raise ConfigError(
            f"no candidate test respects the limits (force limit {limits.max_force:g} N; "
            f"smallest candidate peak force {_smallest_peak(cand_tests):.0f} N)",
            location="--max-force",
        )
    n_free = len(free)
    prior = prior_information(n_free)
    held = sum((t.information for t in existing_tests), np.zeros((n_free, n_free)))
    stack = np.array([t.information for t in feasible])
    result = exchange(stack, n_runs, prior + held, criterion)
    chosen = [feasible[i] for i in result.chosen]
    design = Design(params, list(free), criterion, limits, sampling, noise, cand_tests, chosen,
                    existing_tests, [t for t in compare_tests if t.info is not None],
                    None if compare is None else compare.name, result,
                    ParameterScaling.build(list(free), params, settings.scaling))  # fmt: skip
    if existing_parameters is not None:
        design.existing_conditions = _differing(params, [existing_parameters[r.name]
                                                         for r in existing_runs])  # fmt: skip
    _summarise(design, prior, held, n_runs)
    total = prior + held + sum(t.information for t in chosen)
    covariance = np.linalg.inv(total)
    design.sensitivity = np.array([
        float(np.trace(covariance @ t.information)) if t.info is not None else np.nan
        for t in cand_tests
    ])  # fmt: skip
    return design


def _differing(params: ParameterSet, sets) -> dict[str, tuple[float, float]]:
    out = {}
    for name in params:
        values = [float(p[name]) for p in sets]
        if any(not math.isclose(v, float(params[name]), rel_tol=1e-12) for v in values):
            out[name] = (min(values), max(values))
    return out


def _check_shared_free(run: str, run_params: ParameterSet, params: ParameterSet, free) -> None:
    """The free parameters of an existing run's set must be the design point's."""
    for name in free:
        if not math.isclose(run_params[name], params[name], rel_tol=1e-12, abs_tol=0.0):
            raise ConfigError(
                f"existing run {run}: free parameter {name} is {run_params[name]:.6g} for this "
                f"run but {params[name]:.6g} at the design point; a free parameter is shared "
                "by every run",
                location="--existing",
            )


def spread_evenly(n_total: int, k: int) -> list[int]:
    """k indices spread evenly over n_total (all of them if k >= n_total)."""
    if k >= n_total:
        return list(range(n_total))
    return sorted({int(round(i)) for i in np.linspace(0, n_total - 1, k)})


def _summarise(design: Design, prior, held, n_runs) -> None:
    slope = design.scaling.derivative(np.zeros(len(design.free)))
    crit = design.criterion

    def add(label, tests, base):
        info = base + sum((t.information for t in tests), np.zeros_like(base))
        se_theta = np.sqrt(np.clip(np.diag(np.linalg.inv(info)), 0, None))
        seconds = sum(t.residual_samples / design.sampling.sample_rate for t in tests)
        design.summaries.append(PlanSummary(label, len(tests), se_theta, se_theta * slope,
                                            crit.value(info), seconds))  # fmt: skip

    add("designed", design.chosen, prior)
    if design.existing:
        add("existing", design.existing, prior)
        add("existing + designed", design.existing + design.chosen, prior)
    if design.compare:
        add(f"{design.compare_name}", design.compare, prior)
        picks = spread_evenly(len(design.compare), n_runs)
        if len(picks) < len(design.compare):
            add(f"{len(picks)} runs of {design.compare_name}, spread evenly",
                [design.compare[i] for i in picks], prior)  # fmt: skip


def _smallest_peak(tests: list[Test]) -> float:
    peaks = [t.info.peak_force for t in tests if t.info is not None]
    return min(peaks) if peaks else math.nan


def _candidate_test(c: Candidate, result, sampling: Sampling, noise: NoiseModel,
                    limits: RigLimits | None) -> Test:  # fmt: skip
    if isinstance(result, str):
        return Test(c.name, c.frequency, c.peak_velocity, c.amplitude, c.amplitude_limited,
                    None, 0, math.nan, result)  # fmt: skip
    status = "ok"
    if limits is not None and result.peak_force > limits.max_force:
        status = f"above the force limit ({result.peak_force:.0f} N)"
    return Test(c.name, c.frequency, c.peak_velocity, c.amplitude, c.amplitude_limited, result,
                sampling.residual_samples(c.frequency), noise.sigma(result.peak_force),
                status)  # fmt: skip


def _sampling_of(runs, settings, sample_rate, cycles) -> Sampling:
    """New tests are recorded as given, else as the existing ones (median rate and whole
    cycles), else at 1 kHz for 2 cycles."""
    default = Sampling()
    if runs:
        rates = [1.0 / float(np.median(np.diff(r.time))) for r in runs]
        spans = [float(r.time[-1] - r.time[0]) * r.frequency for r in runs]
        default = Sampling(float(np.median(rates)), max(1.0, float(round(np.median(spans)))))
    rate = default.sample_rate if sample_rate is None else float(sample_rate)
    count = default.cycles if cycles is None else float(cycles)
    if not (math.isfinite(rate) and rate > 0):
        raise ConfigError(f"the sample rate must be positive, got {rate:g} Hz",
                          location="--sample-rate")  # fmt: skip
    if not (math.isfinite(count) and count > 0):
        raise ConfigError(f"cycles must be positive, got {count:g}", location="--cycles")
    return Sampling(rate, count, settings.interval, settings.samples_per_cycle)


def _run_sampling(run, sampling: Sampling) -> Sampling:
    rate = 1.0 / float(np.median(np.diff(run.time)))
    return Sampling(rate, sampling.cycles, sampling.interval, sampling.samples_per_cycle)


def _existing_tests(runs, results, samplings) -> list[Test]:
    from fdident.analysis.noise import estimate_noise
    from fdident.rig.signals import run_frequency

    tests = []
    for run, result, s in zip(runs, results, samplings, strict=True):
        if isinstance(result, str):
            raise ConfigError(f"existing run {run.name}: {result}")
        sigma = estimate_noise(run, run_frequency(run)).sigma  # the cycles it shows
        tests.append(Test(run.name, run.frequency, run.peak_velocity, run.amplitude, False,
                          result, s.residual_samples(run.frequency, len(run.time)),
                          max(sigma, 1e-6 * result.peak_force), "measured"))  # fmt: skip
    return tests
