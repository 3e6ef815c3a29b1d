parameters:
  A_piston: {value: 1017.4, unit: mm^2}
