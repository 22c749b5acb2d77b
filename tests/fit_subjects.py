"""Synthetic subjects for the inverse-optimal-control tests: the optimal movement of a known
mixture, sampled irregularly (120 of 1001 samples, both ends kept) with Gaussian noise."""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

import numpy as np

from solver import solve_spec
from solver.contract.spec import Planar2Spec, ProblemSpec
from solver.formulation.models import MODELS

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
    spec["cost"] = {
        "type": "sum",
        "terms": [{"weight": w, "cost": c} for w, c in json.loads(mixture_json)],
    }
    spec["output"] = {"samples": 1001}
    result = solve_spec(spec)
    assert result["success"], result["message"]
    return np.array(result["trajectory"]["t"]), np.array(result["trajectory"]["q"]).T


def subject(
    task_name: str,
    mixture: list[tuple[float, dict]],
    noise: float = 0.003,
    seed: int = 7,
    samples: int = 120,
) -> tuple[np.ndarray, np.ndarray]:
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


def truncated(
    task_name: str,
    mixture: list[tuple[float, dict]],
    fraction: float = 0.8,
    noise: float = 0.003,
    seed: int = 7,
) -> tuple[np.ndarray, np.ndarray]:
    """The optimal movement cut at ``fraction`` of its duration (not at rest at its end),
    every 8th of the 1001 samples plus N(0, noise^2) rad."""
    t, q = _optimal(task_name, json.dumps(mixture))
    keep = np.flatnonzero(t <= fraction * t[-1])[::8]
    rng = np.random.default_rng(seed)
    return t[keep], q[:, keep] + noise * rng.standard_normal((q.shape[0], keep.size))


def concatenated(
    task_name: str,
    mixture: list[tuple[float, dict]],
    pieces: int = 4,
    noise: float = 0.003,
    seed: int = 7,
) -> tuple[np.ndarray, np.ndarray]:
    """``pieces`` optimal movements back and forth in the task's duration (each a
    ``pieces``-th of it), every 4th sample plus N(0, noise^2) rad."""
    t, q = _optimal(task_name, json.dumps(mixture))
    times = np.concatenate([t[:-1] / pieces + i * t[-1] / pieces for i in range(pieces)])
    rows = np.concatenate([(q if i % 2 == 0 else q[:, ::-1])[:, :-1] for i in range(pieces)], 1)
    keep = np.arange(0, times.size, 4)
    rng = np.random.default_rng(seed)
    return times[keep], rows[:, keep] + noise * rng.standard_normal((q.shape[0], keep.size))


def precise_reach(
    noise: float = 20e-6, distortion: float = 0.01, rest: float = 0.02, seed: int = 3
) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """A manipulandum-like planar reach: 0.14 m in 0.32 s along a straight line, minimum-jerk
    timing distorted by ``distortion`` (``s(tau + distortion sin(pi tau))``), ``rest`` s at
    rest before and after, sampled at 1 kHz with N(0, noise^2) m on each hand coordinate.

    Returns the model spec (Table 1's arm), the times, the joint samples (inverse
    kinematics of the noisy hand) and the noisy hand samples.
    """
    model = {"type": "planar2", "l1": 0.3, "l2": 0.32}
    spec = Planar2Spec(**model)
    duration = 0.32
    t = np.arange(0.0, duration + 2 * rest + 1e-9, 1e-3)
    tau = np.clip((t - rest) / duration, 0.0, 1.0)
    warped = np.clip(tau + distortion * np.sin(np.pi * tau), 0.0, 1.0)
    s = 10 * warped**3 - 15 * warped**4 + 6 * warped**5
    start, end = np.array([-0.07, 0.42]), np.array([0.07, 0.42])
    hand = start[:, None] + np.outer(end - start, s)
    hand = hand + noise * np.random.default_rng(seed).standard_normal(hand.shape)
    entry = MODELS["planar2"]
    q = np.column_stack([entry.inverse_kinematics(spec, hand[:, j]) for j in range(t.size)])
    return model, t, np.unwrap(q, axis=1), hand
