"""armopt.solver: optimal arm movements by the hybrid method of Biess, Nagurka & Flash (2006).

Map of the package (Fig. 1 of the paper, left to right):

- :mod:`solver.problem`   Problem, Boundary, jet symbols (eq. 1, 3, 4)
- :mod:`solver.spec`      the JSON problem spec (pydantic)
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
