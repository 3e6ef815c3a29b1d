"""Model equations: smoothing primitives, valve laws, the damper and the quarter car."""
