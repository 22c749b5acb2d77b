"""armopt.solver: optimal arm movements by the hybrid method of Biess, Nagurka & Flash (2006).

Map of the package (Fig. 1 of the paper, left to right):

- :mod:`solver.problem`         Problem, Boundary, jet symbols (eqs 1, 3, 4)
- :mod:`solver.basis`           Jacobi basis (eqs 5-14), Fourier (eqs 15-20), d_AB (eq. 22)
- :mod:`solver.autodiff`        forward-mode and Taylor-mode AD of a compiled Lagrangian
- :mod:`solver.euler_lagrange`  EL residual (eq. 2), canonical first-order system (eqs 24-27)
- :mod:`solver.compiled`        numba kernels generated from F (derivatives, canonical RHS)
- :mod:`solver.paramopt`        parameter optimization of eq. 23 (sec. 2.2)
- :mod:`solver.shooting`        multiple shooting (eqs 40-46)
- :mod:`solver.dense`, :mod:`solver.integration`   dense output, a-posteriori integration error
- :mod:`solver.certificate`     second-variation certificate (Legendre, Jacobi, Hessian)
- :mod:`solver.hybrid`          ``solve``: the whole pipeline, Solution
- :mod:`solver.status`          Status, Stage: one status type for every stage, one MESSAGES table
- :mod:`solver.models`, :mod:`solver.costs`   the paper's arms, paths and costs
- :mod:`solver.analysis`        speed, curvature, power law, hand-path features
- :mod:`solver.spec`, :mod:`solver.pipeline`  JSON spec in, result document out
- :mod:`solver.result`          the typed result document (ResultDocument)
- :mod:`solver.catalog`         models, costs, bases and limits as data (GET /v1/catalog)
"""

__version__ = "0.1.0"

from .basis import Expansion, FourierBasis, JacobiBasis, boundary_polynomial, distance
from .certificate import Certificate, certify
from .euler_lagrange import CompiledLagrangian, compile_lagrangian
from .hybrid import Solution, emax, solve
from .integration import IntegrationError, integration_error
from .pipeline import build_problem, result_document, solve_spec, validate_spec
from .problem import Boundary, BoundaryKind, JetSymbols, Problem, total_derivative
from .result import ResultDocument
from .spec import ProblemSpec, SolverOptions, ValidatedSpec, canonical_json, spec_hash
from .status import MESSAGES, Stage, Status, message

__all__ = [
    "__version__",
    "Boundary",
    "BoundaryKind",
    "Certificate",
    "CompiledLagrangian",
    "Expansion",
    "IntegrationError",
    "FourierBasis",
    "JacobiBasis",
    "JetSymbols",
    "MESSAGES",
    "Problem",
    "ProblemSpec",
    "ResultDocument",
    "Solution",
    "SolverOptions",
    "Stage",
    "Status",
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
    "result_document",
    "solve",
    "solve_spec",
    "spec_hash",
    "total_derivative",
    "validate_spec",
]
