"""Symbolic validation off the request threads: a bounded pool with a timeout.

Validating a submission can derive a user Lagrangian symbolically (seconds on arm4 with
m = 4). A route awaits :meth:`Validator.run`, which runs the check in a pool of
``validation_workers`` threads with at most ``validation_queue`` checks waiting: the
request holds no thread of the route pool meanwhile (its handler is ``async``), so the
reads are served. A check runs under a time budget of ``validation_timeout`` seconds
(:func:`solver.support.budget.limited`, checked between derivative steps, so that the
thread stops instead of running on after the answer); a derivation stopped by it is a 422
naming the field. A full queue is a 503 with ``Retry-After``.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

from service.api.errors import Invalid, Unavailable
from service.core.config import Settings
from solver.support import budget

__all__ = ["ValidationBusy", "Validator"]

T = TypeVar("T")

#: Seconds a request waits past the budget for a check stuck in one symbolic call (the
#: complexity budgets keep each call short; a sweep's many points share one budget and may
#: take longer without deriving anything).
GRACE = 60.0


class ValidationBusy(Unavailable):
    """Every validation thread is busy and the queue is full."""

    title = "Validation busy"
    kind = "validation-busy"


class Validator:
    """The application's validation pool (``app.state.validator``)."""

    def __init__(self, settings: Settings) -> None:
        self._seconds = settings.validation_timeout
        self._pool = ThreadPoolExecutor(
            settings.validation_workers, thread_name_prefix="armopt-validate"
        )
        self._slots = threading.BoundedSemaphore(
            settings.validation_workers + settings.validation_queue
        )

    def _call(self, check: Callable[[], T]) -> T:
        with budget.limited(self._seconds):
            try:
                return check()
            except budget.BudgetExceeded as exc:  # outside a Lagrangian's own derivation
                raise Invalid(f"cost: the validation stopped: {exc}") from exc

    async def run(self, check: Callable[[], T]) -> T:
        """The result of ``check()`` run in the pool under the time budget.

        Raises
        ------
        ValidationBusy
            The queue is full (503, ``Retry-After``).
        Invalid
            The check ran past its budget (stuck in one symbolic call: the pool's thread
            finishes that call, then stops); or whatever ``check`` raises.
        """
        if not self._slots.acquire(blocking=False):
            raise ValidationBusy(
                "every validation thread is busy and the queue is full; retry shortly"
            )
        future: Future[T] = self._pool.submit(self._call, check)
        future.add_done_callback(lambda _: self._slots.release())
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), self._seconds + GRACE)
        except TimeoutError:
            raise Invalid(
                f"cost: the validation ran past its time budget of {self._seconds:g} s"
            ) from None

    def close(self) -> None:
        """Stop the pool (running checks end at their budget)."""
        self._pool.shutdown(wait=False, cancel_futures=True)
