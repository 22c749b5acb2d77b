"""One control object for a running solve: progress reports, cancel and deadline.

The stages of a solve (parameter optimization, multiple shooting, grid refinement, the
redundancy screen) receive one :class:`Control` instead of three loose arguments: they
:meth:`~Control.report` progress, and ask :meth:`~Control.stop_reason` between iterations
whether to stop (``"cancelled"`` or ``"time_limit"``). The caller builds it from its
callbacks (the service's worker: its heartbeat monitor) and the spec's time limit.

Example
-------
>>> events = []
>>> control = Control(progress=events.append).with_time_limit(60.0)
>>> control.report(stage="paramopt", order=4)
>>> events, control.stop_reason()
([{'stage': 'paramopt', 'order': 4}], '')
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

__all__ = ["Control"]


@dataclass(frozen=True)
class Control:
    """Progress, cancel and deadline of one solve.

    Parameters
    ----------
    progress : callable, optional
        Receives a dict per report (``{"stage": ..., "order": N, "cost": C}``,
        ``{"stage": ..., "iteration": k, "residual": r}``).
    should_stop : callable, optional
        Polled between iterations; ``True`` ends the solve with status CANCELLED.
    deadline : float, optional
        ``time.monotonic()`` value of the time limit.
    """

    progress: Callable[[dict[str, Any]], None] | None = None
    should_stop: Callable[[], bool] | None = None
    deadline: float | None = None

    def report(self, **fields: Any) -> None:
        """Send one progress report (nothing without a ``progress`` callback)."""
        if self.progress is not None:
            self.progress(fields)

    def cancelled(self) -> bool:
        """Whether the caller asked to stop."""
        return self.should_stop is not None and bool(self.should_stop())

    def past_deadline(self) -> bool:
        """Whether the time limit has passed."""
        return self.deadline is not None and time.monotonic() > self.deadline

    def stop_reason(self) -> str:
        """``"cancelled"``, ``"time_limit"`` or ``""`` (go on)."""
        if self.cancelled():
            return "cancelled"
        return "time_limit" if self.past_deadline() else ""

    def remaining(self) -> float | None:
        """Seconds left before the deadline (at least 1e-9), ``None`` without one."""
        if self.deadline is None:
            return None
        return max(1e-9, self.deadline - time.monotonic())

    def with_time_limit(self, seconds: float | None) -> Control:
        """This control with a deadline ``seconds`` from now, or its own if that is earlier
        (``None``: unchanged)."""
        if seconds is None:
            return self
        deadline = time.monotonic() + seconds
        return replace(
            self, deadline=deadline if self.deadline is None else min(deadline, self.deadline)
        )
