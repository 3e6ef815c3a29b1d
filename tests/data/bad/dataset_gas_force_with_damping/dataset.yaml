force: damping
gas_force: {value: 100, unit: N}
