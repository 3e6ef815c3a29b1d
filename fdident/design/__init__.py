"""Experiment design: which rig tests to run next (``fdident design``).

The Fisher information of every candidate sine test comes from the fit's own sensitivities
at the periodic cycle (:mod:`fdident.design.information`); an exchange algorithm chooses the
N tests that minimise a D-, A- or E-criterion of the predicted covariance
(:mod:`fdident.design.exchange`), within the rig's limits (:mod:`fdident.design.candidates`)
and on top of data already measured; :mod:`fdident.design.optimise` runs it and
:mod:`fdident.design.report` writes the rig-ready ``plan.csv``, the report and the plot.
"""

from fdident.design.candidates import RigLimits
from fdident.design.exchange import Criterion, parse_weights
from fdident.design.information import NoiseModel, Sampling
from fdident.design.optimise import Design, design_tests

__all__ = ["Criterion", "Design", "NoiseModel", "RigLimits", "Sampling", "design_tests",
           "parse_weights"]  # fmt: skip
