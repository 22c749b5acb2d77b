"""Layer 5, applications built on the method.

- :mod:`solver.applications.redundancy`  redundancy resolution of the 4-DOF arm (sec. 2.7.1)
- :mod:`solver.applications.inverse`     inverse optimal control: which cost mixture explains a
  movement
- :mod:`solver.applications.assessment`  the verdict of a fit: whether it explains the movement
"""
