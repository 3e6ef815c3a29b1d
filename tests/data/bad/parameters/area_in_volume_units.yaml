parameters:
  A_CO: {value: 0.16, unit: mm^3}
