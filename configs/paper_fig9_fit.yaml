# Fitted with: fdident fit-peaks configs/paper_fig9_targets.csv --params configs/paper_fig9_start.yaml \
#   --free A_CO,k_a,A_FDmax,p_FD_crack,p_max --out <dir>
# Targets: the paper's stated FD characteristic (see configs/paper_fig9_targets.csv). Keeps Tab. 1's
# low-frequency forces; about 400 N less at 0.15 m/s and 12 Hz, about 17 % less at 1.0 m/s.
# This is a parameter set that behaves as the paper's Fig. 9 says, not the paper's own damper.
converged: true
description: fitted by fdident fit-peaks to paper_fig9_targets.csv
fit:
  method: Levenberg-Marquardt on ln(parameters), relative errors
  free:
  - A_CO
  - k_a
  - A_FDmax
  - p_FD_crack
  - p_max
  start:
    A_CO: 8.0e-08
    k_a: 950000.0
    A_FDmax: 5.6e-06
    p_FD_crack: 100000.0
    p_max: 250000.0
  message: no descent step found (local minimum)
  evaluations: 85
  initial_cost: 0.04733767871235397
  final_cost: 2.0161613638702157e-05
  model_options:
    variant: fd
    relief_law: linear
    accumulator_reference: absolute
    fd_opening: corrected
    fd_area: linear
    smoothing: 0.001
parameters:
  A_p: {value: 1017.4, unit: mm^2}
  A_pr: {value: 254.3, unit: mm^2}
  p_g0: {value: 0.6, unit: MPa}
  V_g0: {value: 0.02, unit: m^3}
  n: {value: 1.4, unit: '-'}
  beta: {value: 17000.0, unit: bar}
  rho: {value: 850.0, unit: kg/m^3}
  V_r0: {value: 0.06, unit: dm^3}
  V_c0: {value: 0.08, unit: dm^3}
  A_PVO: {value: 2.2, unit: mm^2}
  c_PVO: {value: 0.99, unit: '-'}
  g_PVR: {value: 0.00038, unit: m^3/s/MPa}
  g_PVC: {value: 0.0013, unit: m^3/s/MPa}
  p_PVR_crack: {value: 1.52, unit: MPa}
  p_PVC_crack: {value: 0.12, unit: MPa}
  A_BVO: {value: 0.5, unit: mm^2}
  c_BVO: {value: 0.93, unit: '-'}
  g_BVR: {value: 0.0017, unit: m^3/s/MPa}
  g_BVC: {value: 0.00027, unit: m^3/s/MPa}
  p_BVR_crack: {value: 0.0, unit: MPa}
  p_BVC_crack: {value: 1.0, unit: MPa}
  A_CO: {value: 0.3140876064901944, unit: mm^2}
  F_0a: {value: 150.0, unit: N}
  A_a: {value: 397.0, unit: mm^2}
  k_a: {value: 2284.3225139955043, unit: N/mm}
  c_CO: {value: 0.7, unit: '-'}
  c_FD: {value: 0.7, unit: '-'}
  A_FDmax: {value: 5.214046020897861, unit: mm^2}
  p_FD_crack: {value: 0.00031676146980095057, unit: MPa}
  p_max: {value: 0.07515467209612775, unit: MPa}
  V_a0: {value: 10.0, unit: cm^3}
