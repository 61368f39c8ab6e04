"""Reports of every result type, in one place (no mujoco at import).

- :mod:`engsim.report.text` -- text and JSON of a solution
- :mod:`engsim.report.plots` -- FRF, mount-force, KE-heatmap and frequency-map plots
"""
