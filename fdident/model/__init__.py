"""Model equations: smoothing primitives, valve laws and the damper."""
