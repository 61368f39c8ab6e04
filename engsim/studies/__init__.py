"""Studies that drive the analysis through parameters: designs of experiments, batches, optimization,
calibration.  No simulation here: a verifier or renderer is handed in as a callable
(:mod:`engsim.workflows` binds MuJoCo's).

- :mod:`engsim.studies.design` -- studies: DOE (full factorial, Latin hypercube) and Monte Carlo cases, built
  in code (:func:`~engsim.studies.design.build_study`) or read from a study file
- :mod:`engsim.studies.batch` -- batches: tasks, executors (local pool, Dask), resumable results, vectorized
  analytic batches, summaries
- :mod:`engsim.studies.optimize` -- design optimization: the design spec, the problem and its Jacobians,
  the DE/SLSQP drivers, robustness
- :mod:`engsim.studies.calibrate` -- model updating: the parameters fitted to measured modes
- :mod:`engsim.studies.numtext` -- floats as text, whole columns at a time (the batch's JSON and CSV)
"""
