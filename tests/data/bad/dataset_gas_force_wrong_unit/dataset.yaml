force: raw
gas_force: {value: 100, unit: mm}
