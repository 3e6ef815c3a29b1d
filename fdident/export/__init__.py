"""Hand a damper model to other tools.

:mod:`fdident.export.fmu` writes the damper model of :mod:`fdident.model.damper` (paper
Eqs. 1–21 with fdident's smoothing and model options) with a parameter set as an FMI 3.0
Model Exchange FMU, for Simulink, Modelica tools and FMPy (``fdident export-fmu``,
``docs/fmu.md``).
"""
