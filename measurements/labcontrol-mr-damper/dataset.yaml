# Metadata read by fdident.rig.read_measurements (keys: docs/rig-data.md).
name: labcontrol-mr-damper
description: >-
  Real shaking-table tests of a magnetorheological (MR) damper, series A (3.212 V),
  10 runs at 0.84-1.21 Hz, 100 Hz sampling. Not a frequency-dependent (FD) damper.
sign_convention: rebound-positive
force: raw
# The force is not tared: it carries a static (presumably gas) force that pushes the rod
# out, -97 to -135 N per run in the rebound-positive files (run_details.csv,
# force_loop_midlevel_N). 113 N is the median over this series; the reader adds it to the
# raw force, so the damping force of each run is centred within about +-20 N of zero.
gas_force: {value: 113, unit: N}
synthetic: false
provenance: >-
  labcontrol-data/mr-damper (Labcontrol, UTFPR), commit e42439f08b227bb08e9923ee2736bedf2f4fe59a,
  Zenodo doi:10.5281/zenodo.4445334, converted to canonical rig CSV; subset copied from
  /work/shared/external-data/labcontrol-mr-damper/.
licence: MIT
