"""Layer 3, the derivation: from a Lagrangian ``F`` to fast numerical functions, automatically.

- :mod:`solver.derivation.autodiff`        forward- and Taylor-mode AD of a compiled ``F``
- :mod:`solver.derivation.kernels`         numba kernels generated from ``F`` (and their cache)
- :mod:`solver.derivation.libraries`       the numba libraries shared by every Lagrangian
- :mod:`solver.derivation.euler_lagrange`  EL residual (eq. 2), canonical system (eqs 24-27)
- :mod:`solver.derivation.legendre`        the Legendre condition, checked before a solve
- :mod:`solver.derivation.cache`           the derivation cache (a spec's ``F`` without SymPy)
- :mod:`solver.derivation.from_spec`       from a validated spec to a :class:`Problem`
"""
