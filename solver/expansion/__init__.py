"""Layer 2, the expansion: trajectories as coefficient vectors (sec. 2.1), pure numpy.

- :mod:`solver.expansion.basis`       Jacobi (eqs 5-14) and Fourier (eqs 15-20) bases, d_AB (eq. 22)
- :mod:`solver.expansion.handpath`    planar hand paths in the m = 1 Jacobi basis
- :mod:`solver.expansion.projection`  measured samples projected onto the bases

It knows no Lagrangian: the feature space and the search need only this layer.
"""
