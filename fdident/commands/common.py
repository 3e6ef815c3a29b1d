"""Flags and helpers shared by the commands that simulate.

Light to import (no CasADi, SciPy or pandas): the parsers of every command are built
from it before the chosen command runs; the model and the simulator are imported in
the helpers that use them.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fdident.parameters import ParameterSet
    from fdident.simulate import Simulator

#: The ``--integrator`` choices, the first the default: :data:`fdident.simulate.INTEGRATORS`
#: (written out so that building the parser does not import the simulator; a test checks
#: that the two agree).
INTEGRATORS = ("radau", "cvodes", "idas")

#: Conditioning of a measured displacement before it drives the model
#: (:mod:`fdident.rig.conditioning`): chosen from each record.
DEFAULT_INPUT_CUTOFF = "auto"


def add_option_argument(parser: argparse.ArgumentParser, note: str = "") -> None:
    """The repeatable ``--option NAME=VALUE`` flag (model options)."""
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=(
            "model option (repeatable): variant=fd|conventional, relief_law=linear|printed, "
            "accumulator_reference=absolute|compression, fd_opening=corrected|printed, "
            "fd_area=linear|quadratic, smoothing=<width in MPa>, friction=none|coulomb" + note
        ),
    )


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The model-option and integrator flags of every simulating command."""
    add_option_argument(parser)
    parser.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        default=INTEGRATORS[0],
        help="radau: compiled Radau IIA, every element converged (default); cvodes/idas: "
        "adaptive SUNDIALS references",
    )


def simulator_from_args(args) -> Simulator:
    from fdident.model.damper import ModelOptions
    from fdident.simulate import SimulationSettings, Simulator

    options = ModelOptions.from_strings(args.option)
    return Simulator(options, SimulationSettings(integrator=args.integrator))


def measured_run_simulator(simulator: Simulator, params,
                           input_cutoff: float | str = DEFAULT_INPUT_CUTOFF):  # fmt: skip
    """``simulate_run(run)`` through the run's measured displacement, conditioned as the fit
    conditions it (:func:`fdident.rig.conditioning.condition_run`), with periodic pre-roll.
    ``params`` is one :class:`ParameterSet`, or a callable of the run name giving each run
    its own (its group and conditions). What was applied is kept per run name in
    ``simulate_run.conditioning``; ``simulate_run.conditioned(run)`` conditions a run once
    (for other parameter sets through the same input, e.g. a prediction band)."""
    from fdident.rig.conditioning import condition_run

    applied, held = {}, {}  # run name -> what drove the model; -> (that run, its inputs)
    params_of = params if callable(params) else (lambda name: params)

    def conditioned(run):
        if run.name not in held or held[run.name][0] is not run:
            held[run.name] = (run, condition_run(run, input_cutoff))
        applied[run.name] = held[run.name][1]
        return applied[run.name]

    def simulate_run(run):
        inputs = conditioned(run)
        return simulator.run_measured(params_of(run.name), run.time, inputs.displacement,
                                      frequency=inputs.frequency)  # fmt: skip

    simulate_run.conditioning = applied
    simulate_run.conditioned = conditioned
    return simulate_run


def add_input_cutoff_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--input-cutoff auto|HZ|0`` flag of the commands that simulate measured records."""
    parser.add_argument(
        "--input-cutoff", default=DEFAULT_INPUT_CUTOFF, metavar="auto|HZ|0",
        help="conditioning of the measured displacement before it drives the model: auto "
        "(default: lines without a counterpart in the force removed, low-pass placed from the "
        "test's harmonics, per run), a fixed zero-phase low-pass [Hz], or 0 for none",
    )  # fmt: skip


def stroke_amplitude(params: ParameterSet) -> float:
    """The smaller of the two stroke limits [m] (readers reject runs beyond it)."""
    from fdident.model.damper import stroke_limits

    low, high = stroke_limits(params)
    return min(-low, high)


def free_names(text: str) -> list[str]:
    """``--free A_CO,k_a`` -> validated list of free-parameter names."""
    from fdident.identify.solve import check_free

    return check_free([name.strip() for name in text.split(",") if name.strip()])


def add_band_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """``--band`` (delta | sampled | replicates: how the fitted.yaml's parameter covariance is
    carried to the outputs, :mod:`fdident.bands`) and ``--band-method``; ``what`` says what
    gets a band."""
    parser.add_argument(
        "--band", choices=("delta", "sampled", "replicates"), default=None,
        help=f"also the 95 %% band of {what} from the fitted.yaml's parameter covariance "
        "(fdident.bands: delta method, sampled parameter sets, or the bootstrap replicates "
        "beside the fitted.yaml; delta costs 2n+1 simulations for n free parameters)",
    )  # fmt: skip
    parser.add_argument(
        "--band-method", default=None, metavar="METHOD",
        help="interval method of the band (default: the one in the fit's ci95)",
    )  # fmt: skip


def add_parallel_arguments(parser: argparse.ArgumentParser, what: str = "cases",
                           workers: int = 2) -> None:  # fmt: skip
    """The ``--workers`` and ``--scheduler`` flags (see :mod:`fdident.parallel`); check the
    scheduler text with :func:`fdident.parallel.parse_scheduler`."""
    parser.add_argument(
        "--workers", type=int, default=workers,
        help=f"local worker processes for the independent {what}; 1 = serially in this "
        f"process; with --scheduler local, the LocalCluster's workers (default {workers})",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", metavar="local|tcp://HOST:PORT",
        help=f"run the {what} on Dask: 'local' starts a LocalCluster of --workers processes "
        "(one thread each) for this command; tcp://HOST:PORT uses that running cluster",
    )  # fmt: skip


def fit_settings_from_args(args):
    """:class:`fdident.identify.FitSettings` from ``--config`` (or the defaults), with the
    model options of ``--option`` on top (the command line wins over the config)."""
    from fdident.identify import FitSettings
    from fdident.model.damper import ModelOptions

    settings = FitSettings.load(args.config) if args.config else FitSettings()
    if args.option:
        merged = {**settings.model_options, **ModelOptions.parse_pairs(args.option)}
        settings.model_options = ModelOptions.from_mapping(merged).as_dict()
    return settings.validate()
