force: raw
gas_force: -120
