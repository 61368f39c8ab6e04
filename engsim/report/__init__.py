"""Reports of every result type, in one place (no mujoco at import).

- :mod:`engsim.report.text` -- text and JSON of a solution (``engsim solve``)
- :mod:`engsim.report.frf` -- text, JSON and CSV of a forced response and an idle shake (``engsim frf``)
- :mod:`engsim.report.verify` -- the cross-validation table (``engsim verify``)
- :mod:`engsim.report.plots` -- FRF, mount-force, KE-heatmap and frequency-map plots
"""
