"""Parameter identification: least squares over all runs on a converged sample map.

``fit(traces, start, free, settings)`` (:mod:`.solve`) is the orchestrator (trust region by
default, IPOPT multiple shooting as an option); the pieces are the parameter scaling
(:mod:`.scaling`), the problem (:mod:`.problem`), the covariance and identifiability
analysis (:mod:`.uncertainty`), the adequacy verdict (:mod:`.adequacy`), the reading
selection (:mod:`.select`), the result with its YAML and report (:mod:`.result`), the Radau
sample map (:mod:`.radau`, compiled by :mod:`.compile`) and multi-start (:mod:`.multistart`).
"""

from fdident.identify.solve import FitSettings, fit

__all__ = ["FitSettings", "fit"]
