"""armopt.solver: optimal arm movements by the hybrid method of Biess, Nagurka & Flash (2006).

The package is built in layers; a module imports only its own layer or lower ones
(``tests/test_layers.py``), from the ground up:

0. :mod:`solver.support`       SymPy on first use, data directories, the solve's Control
1. :mod:`solver.contract`      the JSON spec, its expression language, the result, the statuses
2. :mod:`solver.formulation`   Problem and jet symbols (eqs 1, 3, 4), models, costs
   :mod:`solver.expansion`     Jacobi (eqs 5-14) and Fourier (eqs 15-20) bases, d_AB (eq. 22),
   hand paths, projection of measured samples
3. :mod:`solver.derivation`    AD, numba kernels, Euler-Lagrange equations (eqs 2, 24-27),
   the Legendre condition, the derivation cache, spec -> Problem
4. :mod:`solver.method`        parameter optimization (eq. 23), multiple shooting (eqs 40-46),
   dense output, integration error, certificate, ``solve`` (Fig. 1)
5. :mod:`solver.analysis`      speed, curvature, power law, the value of each cost term
   :mod:`solver.applications`  redundancy resolution (sec. 2.7.1), inverse optimal control
6. :mod:`solver.pipeline`, :mod:`solver.catalog`, :mod:`solver.reproduce`, :mod:`solver.cli`:
   JSON spec in, result document out; what the solver offers; the ``armopt`` command
"""

from solver.contract.result import ResultDocument
from solver.contract.spec import (
    ProblemSpec,
    SolverOptions,
    ValidatedSpec,
    canonical_json,
    spec_hash,
)
from solver.contract.status import MESSAGES, Stage, Status, message
from solver.contract.unions import TypedSpec
from solver.derivation.euler_lagrange import CompiledLagrangian, compile_lagrangian
from solver.derivation.kernels import set_default_cache_dir
from solver.expansion.basis import (
    Basis,
    Expansion,
    FourierBasis,
    JacobiBasis,
    boundary_polynomial,
    distance,
    register_basis,
    signature,
)
from solver.formulation.costs import CostEntry, register_cost
from solver.formulation.models import Model, register_model
from solver.formulation.problem import Boundary, BoundaryKind, JetSymbols, Problem, total_derivative
from solver.method.certificate import Certificate, certify
from solver.method.hybrid import Solution, emax, solve
from solver.method.integration_error import IntegrationError, integration_error
from solver.pipeline import build_problem, result_document, solve_spec, validate_spec
from solver.support.control import Control
from solver.support.version import __version__

__all__ = [
    "__version__",
    "Basis",
    "Boundary",
    "BoundaryKind",
    "Certificate",
    "CompiledLagrangian",
    "Control",
    "CostEntry",
    "Expansion",
    "IntegrationError",
    "FourierBasis",
    "JacobiBasis",
    "JetSymbols",
    "MESSAGES",
    "Model",
    "Problem",
    "ProblemSpec",
    "ResultDocument",
    "Solution",
    "SolverOptions",
    "Stage",
    "Status",
    "TypedSpec",
    "ValidatedSpec",
    "boundary_polynomial",
    "build_problem",
    "canonical_json",
    "certify",
    "compile_lagrangian",
    "distance",
    "emax",
    "integration_error",
    "message",
    "register_basis",
    "register_cost",
    "register_model",
    "result_document",
    "set_default_cache_dir",
    "signature",
    "solve",
    "solve_spec",
    "spec_hash",
    "total_derivative",
    "validate_spec",
]
