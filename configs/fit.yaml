# Fit settings (fdident.identify.FitSettings). Units: seconds, newtons.
solver: trust-region      # trust-region (single shooting, scipy) | gauss-newton (lifted multiple shooting) | ipopt (the same, by IPOPT)
step_tolerance: 1.0e-8    # trust-region: relative change of cost, step or gradient to stop
interval: 0.02            # shooting-interval length [s], at least 20 samples (the first is burn-in)
model_rate: 2000.0        # faster records are decimated to about this rate [Hz] (0 = off)
samples_per_cycle: 0      # residual budget per cycle (0 = every sample)
force_offset: true        # fit a force-sensor offset per run [N]
input_cutoff: auto        # displacement conditioning: auto (from each record) | cutoff [Hz] | 0
hessian: gauss-newton     # ipopt: gauss-newton (lifted) | limited-memory
elements_per_sample: 2    # Radau IIA elements per sample, each solved to convergence
scaling: log              # log | affine
max_iter: 150             # trust region: function evaluations per solve; gauss-newton: sample-map calls; ipopt: iterations
tol: 1.0e-6               # ipopt: NLP error; gauss-newton: relative decrease the full step may still promise
acceptable_tol: 1.0e-5
acceptable_iter: 3
noise_weights: true       # weight each run by its noise estimated from the data (fdident.identify.weights)
mu_strategy: monotone
ipopt_options: {}         # further IPOPT options as they are, e.g. {nlp_scaling_method: none}
threads: 2
model_options: {}         # e.g. {variant: conventional}
held_tolerance: {}        # relative 1-sigma tolerance of held parameters, e.g. {k_a: 0.3, p_max: 0.4}: added to ci95 (docs/model.md, "Held parameters")
held_sensitivity: []      # more held parameters for the report's sensitivity table only, or all
