# Fit settings for the MR-damper data (measurements/labcontrol-mr-damper): the default
# settings (configs/fit.yaml) with the conventional variant, since an MR damper has no FD
# branch. At 100 Hz the defaults already give 20-sample (0.2 s) shooting intervals and cap
# the displacement low-pass at 0.4 x the sampling rate (40 Hz).
model_options: {variant: conventional}
