"""Reports of every result type, in one place: text, JSON, CSV, plots and HTML of results computed before.

Nothing here computes a result, imports MuJoCo, the simulation or the renderer: a report formats what the
analysis, the studies and the simulation computed (the HTML design report's results are computed by
:mod:`engsim.workflows.report`).

- :mod:`engsim.report.text` -- text and JSON of a solution (``engsim solve``)
- :mod:`engsim.report.frf` -- text, JSON and CSV of a forced response and an idle shake (``engsim frf``)
- :mod:`engsim.report.orders` -- text, JSON, CSV, plots of the order response and Campbell diagram (``engsim orders``)
- :mod:`engsim.report.static` -- text and JSON of the load cases' operating points (``engsim static``)
- :mod:`engsim.report.dynamic_stiffness` -- a mount axis's k*(f) curve, fits, effective frequencies, enlarged
  modes (``engsim dynamic-stiffness``)
- :mod:`engsim.report.transient` -- text, JSON, CSV and plots of an event (``engsim transient``)
- :mod:`engsim.report.sensitivity` -- text, JSON and plots of the sensitivities (``engsim sensitivity``)
- :mod:`engsim.report.optimize` -- text, JSON and plots of an optimization (``engsim optimize``)
- :mod:`engsim.report.calibrate` -- text, JSON and plots of a calibration (``engsim calibrate``)
- :mod:`engsim.report.verify` -- the cross-validation table (``engsim verify``)
- :mod:`engsim.report.plots` -- FRF, mount-force, KE-heatmap and frequency-map plots; the one figure of all
- :mod:`engsim.report.html` -- the HTML design report and the batch index page (``engsim report``)
- :mod:`engsim.report.units` -- results in the input's unit system (``--units``)
- :mod:`engsim.report.jsonout` -- the one JSON writer of the ``--json`` outputs: strict, never NaN or Infinity
"""
