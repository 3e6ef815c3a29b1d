"""The quarter-car study (paper Sec. 3.2): the damper in a 2-DOF car over ISO 8608 roads.

One module per concern, in the order a study uses them: :mod:`.roads` (ISO 8608
spectra and seeded profiles), :mod:`.config` (vehicle, end stops, tyre law and
solver settings from ``configs/qcm_tab2.yaml``), :mod:`.quarter_car` (the model and
its CVODES integration, with a pluggable damper), :mod:`.reference` (closed forms for
a linear damper), :mod:`.metrics` (RMS, W_k, reductions), :mod:`.study` (the sweep
road × speed × seed × damper) and :mod:`.plots` (Figs. 15 and 16).
"""
