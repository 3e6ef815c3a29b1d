"""The 2-DOF quarter-car model (paper Sec. 2.2, Eqs. 22–23 with their signs corrected).

Equations of motion, body (sprung) mass M_b and wheel (unsprung) mass M_w::

    M_b z̈1 = −k_s (z1 − z2) − F_s                              # Eq. 23, corrected
    M_w z̈2 =  k_s (z1 − z2) + F_s + (F_t − F_static)           # Eq. 22, corrected

Eqs. 22–23 are printed with positive-feedback springs, which is unstable
(``docs/model.md``); the form above is the standard one.

- z1, z2 [m] are the body and wheel displacements *from static equilibrium* (upward
  positive). With linear springs the weights are carried by the static deflections,
  so gravity drops out of the equations and the state starts at zero deflection.
- F_s = F_d + F_stop [N] is the suspension force in the damper's convention: tension
  (rebound) positive. The damper extension is z1 − z2 [m] and the extension velocity
  ż1 − ż2 [m/s]. The damper is assumed to sit at mid-stroke at static equilibrium.
- F_t [N] is the tyre normal force, F_static = (M_b + M_w)·g [N] the static load, and
  the road x0 [m] acts through the tyre spring: F_t = F_static + k_t (x0 − z2). With the
  option ``tyre="linear"`` (default, the paper's model) that law holds even when it goes
  negative (the tyre would pull the wheel down: lift-off); ``tyre="unilateral"`` sets
  F_t = max(0, F_static + k_t (x0 − z2)), so a lifted wheel flies free. Either way the
  run reports the fraction of time the linear law is negative (lift-off fraction).
- End stops (bump and rebound): smooth progressive springs engaging at a clearance c
  inside the damper's usable stroke (default 20 mm inside, k_stop = 2000 N/mm, h = 9), so
  that a rough road loads the stops instead of driving the chamber volumes negative::

      F_stop = S(ramp(x − x_rebound)) − S(ramp(x_bump − x)),  S(δ) = k_stop·δ·(1 + h·(δ/c)²)

  with :func:`fdident.model.smooth.ramp` of width w (default 0.5 mm): exactly zero before
  contact, so the stops add no stiffness in normal travel (a hyperbolic ramp
  (y + √(y² + w²))/2 added 0.5 % to k_s 58 mm away from contact). A linear 2000 N/mm
  stop 10 mm deep stores only 100 J, far less than the E–F road at 30 m/s brings; the
  progressive stop stores k_stop·c²·(1/2 + h/4) = 2.0 kJ before the end of the stroke.
  The result reports the fraction of time the travel was beyond either clearance and
  beyond the stroke itself.

The damper is pluggable: any object with ``n_states``, CasADi Functions ``rhs`` and
``force`` of (state, displacement, velocity, p), ``initial_state(params)`` and
``stroke(params) -> (x_min, x_max)`` — :class:`fdident.model.damper.DamperModel`
(variants ``"fd"`` and ``"conventional"``) or :class:`LinearDamper`.

The whole car (4 mechanical states plus the damper's) is one CasADi SX ODE integrated by
CVODES (BDF: the damper is stiff) with the output grid built in. The road enters as the
integrator's piecewise input ``u``: on every output interval a cubic Hermite polynomial
of time that matches the road elevation and its velocity at both ends, so the road is
C¹ in time (a piecewise-linear road made CVODES take ~3× more steps).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

from fdident.errors import ConfigError, SimulationError
from fdident.model.smooth import ramp
from fdident.parameters import NAMES, ParameterSet
from fdident.ride.config import QuarterCarConfig

#: Mechanical states of the quarter car, before the damper's own states.
STATE_NAMES = ("body_displacement", "wheel_displacement", "body_velocity", "wheel_velocity")


class Damper(Protocol):
    """What the quarter car needs from a damper model (see the module docstring)."""

    n_states: int
    rhs: ca.Function
    force: ca.Function

    def initial_state(self, params: ParameterSet) -> np.ndarray: ...

    def stroke(self, params: ParameterSet) -> tuple[float, float]: ...


class LinearDamper:
    """A linear viscous damper F = c_s·v (rebound positive), with no states.

    Parameters
    ----------
    damping
        Damping coefficient c_s [N·s/m].
    stroke_limits
        Usable stroke (x_min, x_max) about static equilibrium [m]; default ±78.6 mm,
        the stroke of the Tab. 1 damper.
    """

    n_states = 0

    def __init__(self, damping: float, stroke_limits: tuple[float, float] = (-0.0786, 0.0786)):
        if not damping >= 0:
            raise ConfigError(f"damping coefficient must be >= 0, got {damping} N s/m")
        self.damping = float(damping)
        self.stroke_limits = (float(stroke_limits[0]), float(stroke_limits[1]))
        state = ca.SX.sym("state", 0)
        displacement, velocity = ca.SX.sym("x"), ca.SX.sym("v")
        p = ca.SX.sym("p", len(NAMES))
        args, names = [state, displacement, velocity, p], ["state", "x", "v", "p"]
        self.rhs = ca.Function("linear_rhs", args, [ca.SX(0, 1)], names, ["dstate"])
        self.force = ca.Function("linear_force", args, [self.damping * velocity], names, ["force"])

    def initial_state(self, params: ParameterSet) -> np.ndarray:
        """No states: an empty array."""
        return np.zeros(0)

    def stroke(self, params: ParameterSet) -> tuple[float, float]:
        """The configured stroke (x_min, x_max) [m]."""
        return self.stroke_limits


# The model -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class QuarterCarResult:
    """Time histories of one quarter-car run (SI; displacements from static equilibrium).

    Attributes
    ----------
    time
        Output times [s].
    road_elevation
        Road input x0 [m].
    body_displacement, wheel_displacement
        z1, z2 [m].
    body_velocity, wheel_velocity
        ż1, ż2 [m/s].
    body_acceleration, wheel_acceleration
        z̈1, z̈2 [m/s²].
    damper_force
        F_d, rebound positive [N].
    stop_force
        End-stop force, rebound positive [N].
    tyre_force
        Tyre normal force F_t as the tyre law applies it, static load included [N].
    linear_tyre_force
        F_static + k_t (x0 − z2), negative when the wheel lifts off [N].
    static_tyre_load
        (M_b + M_w)·g [N].
    damper_states
        The damper's own states, shape (n_states, len(time)) [damper's units].
    stroke
        Usable damper stroke (x_min, x_max) [m].
    stop_limits
        Travel at which the bump and rebound stops engage (x_bump, x_rebound) [m].
    """

    time: np.ndarray
    road_elevation: np.ndarray
    body_displacement: np.ndarray
    wheel_displacement: np.ndarray
    body_velocity: np.ndarray
    wheel_velocity: np.ndarray
    body_acceleration: np.ndarray
    wheel_acceleration: np.ndarray
    damper_force: np.ndarray
    stop_force: np.ndarray
    tyre_force: np.ndarray
    linear_tyre_force: np.ndarray
    static_tyre_load: float
    damper_states: np.ndarray
    stroke: tuple[float, float]
    stop_limits: tuple[float, float]

    @property
    def suspension_travel(self) -> np.ndarray:
        """Damper extension from static equilibrium, z1 − z2 [m]."""
        return self.body_displacement - self.wheel_displacement

    @property
    def lift_off_fraction(self) -> float:
        """Fraction of time the linear tyre law is negative (wheel off the road) [-]."""
        return float(np.mean(self.linear_tyre_force < 0.0))

    @property
    def end_stop_fraction(self) -> float:
        """Fraction of time the travel is beyond either stop's contact point [-]."""
        travel = self.suspension_travel
        return float(np.mean((travel < self.stop_limits[0]) | (travel > self.stop_limits[1])))

    @property
    def over_stroke_fraction(self) -> float:
        """Fraction of time the travel is beyond the damper's usable stroke [-]."""
        travel = self.suspension_travel
        return float(np.mean((travel < self.stroke[0]) | (travel > self.stroke[1])))


class QuarterCar:
    """A quarter car with a pluggable damper, integrated by CVODES.

    The ODE is built once with every number as a symbol (vehicle, stops and the damper's
    parameter vector); integrators are built once per output grid and cached.

    Parameters
    ----------
    damper
        The damper model (see :class:`Damper`).
    config
        Vehicle, end stops, tyre law and solver settings.
    """

    #: Vehicle and stop entries at the head of the integrator's parameter vector.
    CAR_PARAMETERS = (
        "body_mass",
        "wheel_mass",
        "spring_stiffness",
        "tyre_stiffness",
        "static_tyre_load",
        "stop_stiffness",
        "bump_stop_limit",
        "rebound_stop_limit",
        "stop_smoothing",
        "stop_clearance",
        "stop_hardening",
    )

    def __init__(self, damper: Damper, config: QuarterCarConfig | None = None):
        self.damper = damper
        self.config = config or QuarterCarConfig()
        self.config.validate()
        self.n_states = len(STATE_NAMES) + int(damper.n_states)
        self._integrators: dict[tuple[int, float], ca.Function] = {}
        self._output_maps: dict[int, ca.Function] = {}
        self._stepper = None
        self._build()

    def _build(self) -> None:
        x = ca.SX.sym("x", self.n_states)
        time = ca.SX.sym("t")
        road = ca.SX.sym("u", 5)  # interval start time [s], then Hermite coefficients
        car = ca.SX.sym("car", len(self.CAR_PARAMETERS))
        damper_p = ca.SX.sym("p", len(NAMES))
        # Road elevation on this interval: c0 + c1 τ + c2 τ² + c3 τ³, τ = t − t_k.
        tau = time - road[0]
        elevation = road[1] + tau * (road[2] + tau * (road[3] + tau * road[4]))
        derivative, _ = self._equations(x, elevation, car, damper_p)
        self._dae = {
            "x": x,
            "t": time,
            "u": road,
            "p": ca.vertcat(car, damper_p),
            "ode": derivative,
        }
        road_sample = ca.SX.sym("x0")
        _, outputs = self._equations(x, road_sample, car, damper_p)
        self._outputs = ca.Function(
            "quarter_car_outputs", [x, road_sample, car, damper_p], [ca.vertcat(*outputs)]
        )
        self._balances = ca.Function(
            "quarter_car_balances",
            [x, road_sample, car, damper_p],
            list(self._conservation_form(x, road_sample, car, damper_p)),
        )

    def _conservation_form(self, x, elevation, car, damper_p):
        derivative, _ = self._equations(x, elevation, car, damper_p)
        damper_state = x[4:]
        storage, flux = getattr(self.damper, "storage", None), getattr(self.damper, "flux", None)
        if storage is None or flux is None:  # a damper given only as ẋ = rhs: Q = x
            return x, derivative
        extension, extension_velocity = x[0] - x[1], x[2] - x[3]
        stored = storage(damper_state, extension, damper_p)
        # d/dt Q_d(s, z1 − z2) = flux at fixed travel + ∂Q_d/∂(z1, z2)·(ż1, ż2): the
        # chamber walls move with the piston.
        moving_walls = ca.mtimes(ca.jacobian(stored, x)[:, :2], x[2:4])
        damper_flux = flux(damper_state, extension, extension_velocity, damper_p) + moving_walls
        return ca.vertcat(x[:4], stored), ca.vertcat(derivative[:4], damper_flux)

    def balances(self, state, elevation, car, damper_p):
        """The car's balances in conservation form, d Q(state)/dt = F(state, elevation).

        The mechanical states store themselves (Q = z1, z2, ż1, ż2); the damper's states
        store :meth:`fdident.model.damper.DamperModel.storage` at the current travel
        (chamber oil volumes [m³]), so ẋ = (∂Q/∂x)⁻¹·F is the ODE that CVODES integrates.
        A damper without ``storage`` and ``flux`` stores its states themselves.

        Parameters
        ----------
        state
            Car state (SX or numbers, :attr:`n_states`).
        elevation
            Road elevation x0 [m].
        car, damper_p
            Values of :attr:`CAR_PARAMETERS` and the damper's parameter vector.

        Returns
        -------
        (Q, F), each of length :attr:`n_states`.
        """
        return tuple(self._balances(state, elevation, car, damper_p))

    def output_function(self, state, elevation, car, damper_p):
        """Body and wheel accelerations, damper, stop and tyre forces, linear tyre force."""
        return self._outputs(state, elevation, car, damper_p)

    @property
    def n_damper_parameters(self) -> int:
        """Length of the damper's parameter vector."""
        return len(NAMES)

    def _equations(self, x, elevation, car, damper_p):
        (mb, mw, ks, kt, static_load, k_stop, bump_limit, rebound_limit, w_stop, clearance,
         hardening) = (car[i] for i in range(len(self.CAR_PARAMETERS)))  # fmt: skip
        z1, z2, v1, v2 = x[0], x[1], x[2], x[3]
        damper_state = x[4:]
        extension, extension_velocity = z1 - z2, v1 - v2
        damper_force = self.damper.force(damper_state, extension, extension_velocity, damper_p)
        damper_rate = self.damper.rhs(damper_state, extension, extension_velocity, damper_p)
        rebound_depth = ramp(extension - rebound_limit, w_stop)
        bump_depth = ramp(bump_limit - extension, w_stop)
        stop_force = k_stop * (  # progressive: (1 + h) k_stop at the end of the stroke
            rebound_depth * (1 + hardening * (rebound_depth / clearance) ** 2)
            - bump_depth * (1 + hardening * (bump_depth / clearance) ** 2)
        )
        suspension_force = damper_force + stop_force  # rebound (tension) positive
        linear_tyre = static_load + kt * (elevation - z2)
        tyre = linear_tyre if self.config.tyre == "linear" else ca.fmax(linear_tyre, 0)
        body_acceleration = (-ks * extension - suspension_force) / mb  # Eq. 23, corrected
        wheel_acceleration = (  # Eq. 22, corrected
            ks * extension + suspension_force + (tyre - static_load)
        ) / mw
        derivative = ca.vertcat(v1, v2, body_acceleration, wheel_acceleration, damper_rate)
        outputs = [
            body_acceleration,
            wheel_acceleration,
            damper_force,
            stop_force,
            tyre,
            linear_tyre,
        ]
        return derivative, outputs

    # Numbers -------------------------------------------------------------------------------

    def car_vector(self, params: ParameterSet) -> list[float]:
        """Values of :attr:`CAR_PARAMETERS` for a damper parameter set (SI)."""
        vehicle, stops = self.config.vehicle, self.config.end_stops
        x_min, x_max = self.damper.stroke(params)
        return [
            vehicle.body_mass,
            vehicle.wheel_mass,
            vehicle.spring_stiffness,
            vehicle.tyre_stiffness,
            vehicle.static_tyre_load,
            stops.stiffness,
            x_min + stops.clearance,
            x_max - stops.clearance,
            stops.smoothing,
            stops.clearance,
            stops.hardening,
        ]

    def integrator(self, count: int, step: float) -> ca.Function:
        """The CVODES integrator for ``count`` output steps of ``step`` seconds (cached)."""
        key = (int(count), float(step))
        if key not in self._integrators:
            solver = self.config.solver
            grid = step * np.arange(1, count + 1)
            options = {
                "reltol": solver.relative_tolerance,
                "abstol": solver.absolute_tolerance,
                "max_num_steps": int(solver.max_steps),
            }
            self._integrators[key] = ca.integrator(
                "quarter_car", "cvodes", self._dae, 0.0, grid, options
            )
        return self._integrators[key]

    def simulate(
        self, time, road_elevation, road_velocity, params: ParameterSet
    ) -> QuarterCarResult:
        """Drive the quarter car over a road given at equally spaced times.

        Parameters
        ----------
        time
            Output times, equally spaced, starting at 0 [s].
        road_elevation
            Road input x0 at those times [m].
        road_velocity
            dx0/dt at those times [m/s] (the road is interpolated by cubic Hermite
            polynomials between samples).
        params
            Damper parameters (ignored by :class:`LinearDamper`).

        Returns
        -------
        QuarterCarResult
            Time histories on the grid of ``time``.

        Raises
        ------
        ConfigError
            If the time grid is not equally spaced from 0 or the arrays disagree.
        SimulationError
            If CVODES fails (the message says at which time it stopped, if known).
        """
        t = np.asarray(time, dtype=float)
        y = np.asarray(road_elevation, dtype=float)
        d = np.asarray(road_velocity, dtype=float)
        step = _check_grid(t, y, d)
        h = step
        slope = np.diff(y) / h
        hermite = np.vstack(
            [
                t[:-1],
                y[:-1],
                d[:-1],
                (3.0 * slope - 2.0 * d[:-1] - d[1:]) / h,
                (d[:-1] + d[1:] - 2.0 * slope) / h**2,
            ]
        )
        car = self.car_vector(params)
        p = np.concatenate([car, params.vector()])
        initial = np.concatenate(
            [[y[0], y[0], 0.0, 0.0], np.asarray(self.damper.initial_state(params), float)]
        )
        stepper = self.stepper() if self.config.solver.method == "radau" else None
        if stepper is not None:
            states, outputs = stepper.run(initial, hermite[1:], y, p, step, self.config.solver)
            return self._result(t, y, states, car, params, outputs)
        integrator = self.integrator(t.size - 1, step)
        try:
            solution = integrator(x0=initial, p=p, u=hermite)
        except RuntimeError as exc:
            reached = integrator.stats().get("tcur", float("nan"))
            raise SimulationError(
                f"CVODES failed at t = {reached:.4g} s of {t[-1]:.4g} s: "
                f"{str(exc).splitlines()[-1][:200]}"
            ) from None
        states = np.hstack([initial[:, None], np.asarray(solution["xf"])])
        return self._result(t, y, states, car, params)

    def stepper(self):
        """The compiled Radau integrator of this car (built once), or None without a C
        compiler (a warning says so once; CVODES then integrates)."""
        if self._stepper is None:
            from fdident.errors import BuildError
            from fdident.ride.radau_car import RadauCar

            try:
                self._stepper = RadauCar(self, stages=self.config.solver.radau_stages)
            except BuildError as exc:
                warnings.warn(f"{exc}; the quarter car falls back to CVODES", stacklevel=2)
                self._stepper = False
        return self._stepper or None

    def _result(self, t, y, states, car, params, outputs=None) -> QuarterCarResult:
        n = t.size
        if outputs is None:
            if n not in self._output_maps:
                self._output_maps[n] = self._outputs.map(n)
            outputs = np.asarray(self._output_maps[n](states, y[None, :], car, params.vector()))
        body_acc, wheel_acc, damper_force, stop_force, tyre, linear_tyre = outputs
        car_values = dict(zip(self.CAR_PARAMETERS, car, strict=True))
        return QuarterCarResult(
            time=t,
            road_elevation=y,
            body_displacement=states[0],
            wheel_displacement=states[1],
            body_velocity=states[2],
            wheel_velocity=states[3],
            body_acceleration=body_acc,
            wheel_acceleration=wheel_acc,
            damper_force=damper_force,
            stop_force=stop_force,
            tyre_force=tyre,
            linear_tyre_force=linear_tyre,
            static_tyre_load=car_values["static_tyre_load"],
            damper_states=states[4:],
            stroke=tuple(float(v) for v in self.damper.stroke(params)),
            stop_limits=(car_values["bump_stop_limit"], car_values["rebound_stop_limit"]),
        )

    def drive(self, profile, speed: float, distance: float, sample_rate: float, params):
        """Drive at constant speed over a :class:`fdident.ride.roads.RoadProfile`.

        Parameters
        ----------
        profile
            Road profile (elevation against distance).
        speed
            Vehicle speed [m/s], positive.
        distance
            Distance driven from the profile's start [m], at most its length.
        sample_rate
            Output sampling rate [Hz].
        params
            Damper parameters.

        Returns
        -------
        QuarterCarResult
        """
        from scipy.interpolate import CubicSpline

        if not (np.isfinite(speed) and speed > 0):
            raise ConfigError(f"speed must be positive, got {speed} m/s")
        if not 0 < distance <= profile.distance[-1] + 1e-9:
            raise ConfigError(
                f"distance {distance} m must be positive and at most the profile length "
                f"{profile.distance[-1]:g} m"
            )
        count = int(round(distance / speed * sample_rate))
        time = np.arange(count + 1) / sample_rate
        spline = CubicSpline(profile.distance, profile.elevation)
        position = np.minimum(speed * time, profile.distance[-1])
        return self.simulate(time, spline(position), speed * spline(position, 1), params)


def _check_grid(t: np.ndarray, y: np.ndarray, d: np.ndarray) -> float:
    """Return the time step after checking that the grid is uniform from 0 and sizes agree."""
    if t.ndim != 1 or t.size < 2 or y.shape != t.shape or d.shape != t.shape:
        raise ConfigError("time, road elevation and road velocity must be 1-D of equal length")
    step = float(t[1] - t[0])
    if t[0] != 0 or not step > 0 or not np.allclose(np.diff(t), step, rtol=1e-9, atol=0):
        raise ConfigError("time must start at 0 and be equally spaced")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(d))):
        raise ConfigError("road elevation and velocity must be finite")
    return step
