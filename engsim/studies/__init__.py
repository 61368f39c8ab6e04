"""Studies that drive the analysis through parameters.

- :mod:`engsim.studies.design` -- study files: DOE (full factorial, Latin hypercube) and Monte Carlo cases
- :mod:`engsim.studies.batch` -- executors (local pool, Dask), resumable results, vectorized analytic batches
"""
