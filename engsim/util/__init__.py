"""Small helpers below every layer, with no engsim imports of their own.

- :mod:`engsim.util.blas` -- OpenBLAS thread count for small linear algebra (verify, optimize)
- :mod:`engsim.util.version` -- engsim's own version (``engsim.__version__``)
- :mod:`engsim.util.background` -- a background worker thread for file writing (batch, render)
"""
