# Tab. 3 of the paper: the rig and simulation test plan, 15 frequencies x 5 peak velocities
# (75 runs). The displacement amplitude of each run is a = v / (2 pi f); Tab. 3 prints it
# rounded to 0.1 mm. With Tab. 1, 0.5 m/s at 1 Hz (79.6 mm) exceeds the usable stroke
# (+-78.6 mm) and is skipped.
name: Tab. 3
frequencies: {value: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15], unit: Hz}
peak_velocities: {value: [0.05, 0.15, 0.25, 0.35, 0.50], unit: m/s}
