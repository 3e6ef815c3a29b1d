parameters:
  A_p: {value: -1017.4, unit: mm^2}
