"""numba libraries shared by every Lagrangian, loaded as source by :mod:`solver.derivation.kernels`.

- ``canonical.py``  the canonical system (eqs 24-27) from F's derivatives
- ``taylor.py``     Taylor mode of F's gradient along a jet

They are compiled once per cache directory, never imported as modules.
"""
