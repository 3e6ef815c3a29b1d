# Start for fits to measurements/example-fd-damper (make demo, README): paper_fig9_fit.yaml,
# the set that generated the data, with g_PVR, p_PVR_crack, A_PVO, A_CO, A_FDmax, p_max 30 % off
# (alternately x1.3 and x0.7).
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
  A_PVO: {value: 2.8600000000000003, unit: mm^2}
  c_PVO: {value: 0.99, unit: '-'}
  g_PVR: {value: 0.000494, unit: m^3/s/MPa}
  g_PVC: {value: 0.0013, unit: m^3/s/MPa}
  p_PVR_crack: {value: 1.064, unit: MPa}
  p_PVC_crack: {value: 0.12, unit: MPa}
  A_BVO: {value: 0.5, unit: mm^2}
  c_BVO: {value: 0.93, unit: '-'}
  g_BVR: {value: 0.0017, unit: m^3/s/MPa}
  g_BVC: {value: 0.00027, unit: m^3/s/MPa}
  p_BVR_crack: {value: 0.0, unit: MPa}
  p_BVC_crack: {value: 1.0, unit: MPa}
  A_CO: {value: 0.2198613245431361, unit: mm^2}
  F_0a: {value: 150.0, unit: N}
  A_a: {value: 397.0, unit: mm^2}
  k_a: {value: 2284.3225139955043, unit: N/mm}
  c_CO: {value: 0.7, unit: '-'}
  c_FD: {value: 0.7, unit: '-'}
  A_FDmax: {value: 6.77825982716722, unit: mm^2}
  p_FD_crack: {value: 0.00031676146980095057, unit: MPa}
  p_max: {value: 0.05260827046728942, unit: MPa}
  V_a0: {value: 10.0, unit: cm^3}
