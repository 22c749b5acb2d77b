"""Layer 0, support: what every layer may use and that knows nothing of the method.

- :mod:`solver.support.budget`     a time budget and a cancel check for long symbolic work
- :mod:`solver.support.cachedir`   where the per-user cache lives (ARMOPT_CACHE_DIR, XDG)
- :mod:`solver.support.lazy`       SymPy imported on first use
- :mod:`solver.support.resources`  data directories shipped with the package (``examples/``)
- :mod:`solver.support.threads`    one BLAS thread per solve (threadpoolctl)
"""
