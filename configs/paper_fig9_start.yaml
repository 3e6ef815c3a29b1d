# Start of the Fig. 9 peak fit: Tab. 1 (errata applied) with p_FD_crack 0.7 -> 0.1 MPa and
# A_CO 0.16 -> 0.08 mm^2, chosen from a coarse scan so that the FD valve opens at 12 Hz.
# From Tab. 1 itself the fit stays in a flat region where the FD valve never opens.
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
  A_CO: {value: 0.08, unit: mm^2}
  F_0a: {value: 150.0, unit: N}
  A_a: {value: 397.0, unit: mm^2}
  k_a: {value: 950.0, unit: N/mm}
  c_CO: {value: 0.7, unit: '-'}
  c_FD: {value: 0.7, unit: '-'}
  A_FDmax: {value: 5.6, unit: mm^2}
  p_FD_crack: {value: 0.1, unit: MPa}
  p_max: {value: 0.25, unit: MPa}
  V_a0: {value: 10.0, unit: cm^3}
