"""Parameter identification: multiple-shooting least squares solved by IPOPT.

``fit(traces, start, free, settings)`` (:mod:`.solve`) is the orchestrator; the pieces are the
parameter scaling (:mod:`.scaling`), the NLP (:mod:`.problem`), the covariance
and identifiability analysis (:mod:`.uncertainty`), the result with its YAML
and report (:mod:`.result`), the Radau sample step (:mod:`.radau`, compiled by
:mod:`.compile`) and multi-start (:mod:`.multistart`).
"""

from fdident.identify.solve import FitSettings, fit

__all__ = ["FitSettings", "fit"]
