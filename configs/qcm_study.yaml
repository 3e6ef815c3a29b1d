# Quarter-car ride study of the paper (Sec. 2.2 and 3.2), read by fdident.ride.study.
# Plain numbers in the units given in each comment; the `fdident qcm` flags override them.
description: Paper's QCM study, ISO 8608 boundary classes A-B, C-D, E-F at 10/20/30 m/s, 300 m
roads: [A-B, C-D, E-F]        # ISO 8608 classes (A..H) or class boundaries (A-B..G-H)
speeds: [10, 20, 30]          # [m/s] = 36, 72, 108 km/h
seeds: [0, 1, 2, 3, 4]        # random-phase seeds; metrics are averaged over them
distance: 300                 # [m] driven per case
sample_rate: 1000             # [Hz] simulation output and metric sampling
band: [0.011, 2.83]           # [cycle/m] spatial band of the profiles
road_spacing: 0.05            # [m] profile sample spacing
history_road: C-D             # Fig. 15 case (first seed)
history_speed: 20             # [m/s]
