stroke: {value: 5, unit: mm}
