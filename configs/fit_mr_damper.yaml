# Fit settings for the 100 Hz MR-damper data (measurements/labcontrol-mr-damper):
# 20 samples per shooting interval instead of 2 at the default 20 ms, and the displacement
# low-pass capped by the sampling rate (0.4 x 100 Hz).
interval: 0.2
input_cutoff: 40.0
max_iter: 150
model_options: {variant: conventional}
