"""Synthetic subjects for the inverse-optimal-control tests: the optimal movement of a known
mixture, sampled irregularly (120 of 1001 samples, both ends kept) with Gaussian noise."""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

import numpy as np

from solver import solve_spec
from solver.contract.spec import ProblemSpec

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

JOINT_JERK = {"type": "expression", "m": 3, "lagrangian": "d3q1**2+d3q2**2"}
HAND_JERK = {"type": "msd", "m": 3}
MCTC = {"type": "mctc", "plane": "horizontal"}
GEODESIC = {"type": "geodesic"}


def task(name: str) -> dict:
    """A spec whose model, duration and boundary are the task's: an example's name
    (``msd-m3``: Table 1's arm and boundary)."""
    return copy.deepcopy(json.loads((EXAMPLES / f"{name}.json").read_text()))


@functools.cache
def _optimal(task_name: str, mixture_json: str) -> tuple[np.ndarray, np.ndarray]:
    spec = task(task_name)
    spec["cost"] = {"type": "sum", "terms": [{"weight": w, "cost": c}
                                             for w, c in json.loads(mixture_json)]}
    spec["output"] = {"samples": 1001}
    result = solve_spec(spec)
    assert result["success"], result["message"]
    return np.array(result["trajectory"]["t"]), np.array(result["trajectory"]["q"]).T


def subject(task_name: str, mixture: list[tuple[float, dict]], noise: float = 0.003,
            seed: int = 7, samples: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """``(t, values)``: the optimal movement of ``sum w_k F_k`` at ``samples`` irregular
    times of 1001 (ends included) plus N(0, noise^2) rad."""
    t, q = _optimal(task_name, json.dumps(mixture))
    rng = np.random.default_rng(seed)
    inner = rng.choice(np.arange(1, t.size - 1), samples - 2, replace=False)
    idx = np.sort(np.r_[0, inner, t.size - 1])
    return t[idx], q[:, idx] + noise * rng.standard_normal((q.shape[0], idx.size))


def specs(task_name: str, terms: list[dict]) -> tuple:
    """The task's model spec and the terms as cost specs."""
    spec = task(task_name)
    spec["cost"] = {"type": "sum", "terms": [{"weight": 1.0, "cost": c} for c in terms]}
    parsed = ProblemSpec.model_validate(spec)
    return parsed.model, [t.cost for t in parsed.cost.terms]
