"""A time budget and a cancel check for long symbolic work (derivation, kernel generation).

SymPy differentiates in Python calls that cannot be interrupted from outside.
:func:`check` is called between such calls (each total time derivative, each gradient and
Hessian entry of the compiled kernels) and raises :class:`BudgetExceeded` once the budget
of the running context (:func:`limited`) is spent or its cancel check says stop; outside
:func:`limited` it does nothing. The budget lives in a context variable, so each thread
(an API validation, a worker's solve) has its own.
"""

from __future__ import annotations

import contextvars
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ["BudgetExceeded", "check", "limited"]


class BudgetExceeded(RuntimeError):
    """Symbolic work stopped: cancelled, or past its deadline.

    Attributes
    ----------
    cancelled : bool
        The cancel check said stop (else the deadline passed).
    seconds : float or None
        The time budget, s (``None`` when cancelled without one).
    """

    def __init__(self, cancelled: bool, seconds: float | None) -> None:
        self.cancelled, self.seconds = cancelled, seconds
        super().__init__("cancelled" if cancelled else f"time budget of {seconds:g} s exceeded")


@dataclass(frozen=True)
class _Budget:
    deadline: float | None
    seconds: float | None
    should_stop: Callable[[], bool] | None


_CURRENT: contextvars.ContextVar[_Budget | None] = contextvars.ContextVar(
    "armopt_budget", default=None
)


@contextmanager
def limited(
    seconds: float | None = None, should_stop: Callable[[], bool] | None = None
) -> Iterator[None]:
    """Run the block under a budget of ``seconds`` (from now) and a cancel check.

    Nested budgets: the inner one applies inside its block (the outer one again after it).
    """
    deadline = None if seconds is None else time.monotonic() + seconds
    token = _CURRENT.set(_Budget(deadline, seconds, should_stop))
    try:
        yield
    finally:
        _CURRENT.reset(token)


def check() -> None:
    """Raise :class:`BudgetExceeded` if the running budget is spent or cancelled.

    Raises
    ------
    BudgetExceeded
    """
    budget = _CURRENT.get()
    if budget is None:
        return
    if budget.should_stop is not None and budget.should_stop():
        raise BudgetExceeded(True, budget.seconds)
    if budget.deadline is not None and time.monotonic() > budget.deadline:
        raise BudgetExceeded(False, budget.seconds)
