"""Layer 4, the method (Fig. 1): parameter optimization, multiple shooting, their checks.

- :mod:`solver.method.paramopt`           parameter optimization of eq. 23 (sec. 2.2)
- :mod:`solver.method.stopping`           cancel, time limit, a cost running away
- :mod:`solver.method.dop853`             the DOP853 tableau
- :mod:`solver.method.shooting`           multiple shooting (eqs 40-46)
- :mod:`solver.method.dense_output`       DOP853's continuous extension of the shooting flow
- :mod:`solver.method.integration_error`  a-posteriori global integration error
- :mod:`solver.method.hermite`            Hermite interpolation of node jets (flow-independent
  E_max)
- :mod:`solver.method.certificate`        second-variation certificate (Legendre, Jacobi)
- :mod:`solver.method.hybrid`             ``solve``: the hybrid method, Solution
"""
