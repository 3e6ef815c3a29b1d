# Tab. 1 of the paper ("Set of AMESIM model parameters"), as printed, in the paper's units.
# Two unit errata are corrected here (docs/model.md, "Tab. 1 units"):
#   - beta: printed as 17,000 Pa; it is 17,000 bar = 1.7e9 Pa (at 17 kPa a 1 MPa rise would need
#     litres of compression).
#   - A_CO: printed in mm^3; it is an area, given here in mm^2 with the printed number 0.16.
# V_g0 = 0.02 m^3 (20 litres) is kept as printed: implausible for a damper but harmless
# (the gas pressure stays within 0.599-0.601 MPa).
# The relief slopes g are in m^3/s/MPa as Tab. 1 prints them (a slope: the linear relief law).
# V_a0 is not in the paper: the accumulator dead volume on its preload stop (fdident default).
description: Tab. 1 of the paper with the beta and A_CO unit errata applied
source: fd-damper-paper, Tab. 1
parameters:
  # Damper and oil
  A_p: {value: 1017.4, unit: mm^2}
  A_pr: {value: 254.3, unit: mm^2}
  p_g0: {value: 0.6, unit: MPa}
  V_g0: {value: 0.02, unit: m^3}
  n: {value: 1.4, unit: '-'}
  beta: {value: 17000, unit: bar}
  rho: {value: 850, unit: kg/m^3}
  V_r0: {value: 0.06, unit: dm^3}
  V_c0: {value: 0.08, unit: dm^3}
  # Piston valve
  A_PVO: {value: 2.2, unit: mm^2}
  c_PVO: {value: 0.99, unit: '-'}
  g_PVR: {value: 3.8e-4, unit: m^3/s/MPa}
  g_PVC: {value: 1.3e-3, unit: m^3/s/MPa}
  p_PVR_crack: {value: 1.52, unit: MPa}
  p_PVC_crack: {value: 0.12, unit: MPa}
  # Base valve
  A_BVO: {value: 0.5, unit: mm^2}
  c_BVO: {value: 0.93, unit: '-'}
  g_BVR: {value: 1.7e-3, unit: m^3/s/MPa}
  g_BVC: {value: 2.7e-4, unit: m^3/s/MPa}
  p_BVR_crack: {value: 0.0, unit: MPa}
  p_BVC_crack: {value: 1.0, unit: MPa}
  # FD valve
  A_CO: {value: 0.16, unit: mm^2}   # printed "mm^3": an area (erratum)
  F_0a: {value: 150, unit: N}
  A_a: {value: 397, unit: mm^2}
  k_a: {value: 950, unit: N/mm}
  c_CO: {value: 0.7, unit: '-'}
  c_FD: {value: 0.7, unit: '-'}
  A_FDmax: {value: 5.6, unit: mm^2}
  p_FD_crack: {value: 0.7, unit: MPa}
  p_max: {value: 0.25, unit: MPa}
  # Added by fdident (not in Tab. 1)
  V_a0: {value: 10.0, unit: cm^3}
