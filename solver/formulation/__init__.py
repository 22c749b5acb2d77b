"""Layer 2, the formulation: the variational problem of eq. 1 as data and SymPy expressions.

- :mod:`solver.formulation.problem`  Problem, Boundary, jet symbols (eqs 1, 3, 4)
- :mod:`solver.formulation.models`   the mechanical models and their registry ``MODELS``
- :mod:`solver.formulation.costs`    the performance indices and their registry ``COSTS``
- :mod:`solver.formulation.symbols`  the symbol table of an expression Lagrangian on a model

Nothing here is compiled or solved: the derivation (:mod:`solver.derivation`) sits above.
"""
