# Fit settings (fdident.identify.FitSettings). Units: seconds, newtons.
interval: 0.02            # shooting-interval length [s]
samples_per_cycle: 0      # residual budget per cycle (0 = every sample)
force_offset: true        # fit a force-sensor offset per run [N]
input_cutoff: 100.0       # zero-phase low-pass of the measured displacement [Hz]
hessian: gauss-newton     # gauss-newton (lifted) | limited-memory
elements_per_sample: 2    # Radau IIA elements per sample, each solved to convergence
scaling: log              # log | affine
max_iter: 150
tol: 1.0e-6
acceptable_tol: 1.0e-5
acceptable_iter: 3
mu_strategy: monotone
threads: 2
model_options: {}         # e.g. {variant: conventional}
