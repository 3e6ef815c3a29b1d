# Quarter-car model (QCM) of the paper, Tab. 2: a front quarter of a 2,400 kg vehicle,
# 60:40 front/rear, body natural frequency ~0.7 Hz. Read by fdident.ride.config.
# Values carry their units and are converted to SI once on load; unknown keys are errors.
description: Tab. 2 quarter car with end stops just inside the damper stroke
source: fd-damper-paper Tab. 2 (masses, stiffnesses); end stops and tyre law added by fdident
quarter_car:
  body_mass: {value: 720, unit: kg}
  wheel_mass: {value: 30, unit: kg}
  tyre_stiffness: {value: 200, unit: kN/m}
  spring_stiffness: {value: 15, unit: kN/m}
  gravity: {value: 9.81, unit: m/s^2, note: static tyre load only}
end_stops:
  clearance: {value: 20, unit: mm, note: stops touch 20 mm inside each end of the stroke}
  stiffness: {value: 2000, unit: N/mm, note: initial rate}
  smoothing: {value: 0.5, unit: mm}
  hardening: {value: 9, unit: '-', note: rate rises to (1 + 9) x 2000 N/mm at the stroke end}
# linear: F_t = F_static + k_t (x0 - z2) even when negative (the paper's model);
# unilateral: F_t = max(0, ...), the lifted wheel flies free.
tyre: linear
solver:
  relative_tolerance: 1.0e-6
  absolute_tolerance: 1.0e-8
  max_steps: 20000
