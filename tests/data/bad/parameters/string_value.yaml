parameters:
  A_p: {value: 'large', unit: mm^2}
