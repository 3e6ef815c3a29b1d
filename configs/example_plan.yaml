# Plan of the bundled example data set (measurements/example-fd-damper): 3 frequencies x
# 3 peak velocities from Tab. 3, small enough for `make demo` to fit it in a few minutes.
name: example (subset of Tab. 3)
frequencies: {value: [2, 6, 12], unit: Hz}
peak_velocities: {value: [0.05, 0.15, 0.5], unit: m/s}
