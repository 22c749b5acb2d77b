"""Publishing off the request path: the API never waits for the broker.

A submission commits its job rows (``enqueued_at`` empty: the outbox entry) and hands the
ids to the process's :class:`Publisher`, whose thread publishes them in batches over one
broker connection (:func:`service.worker.tasks.publish_many`) and records the publication. A broker
that is down, or accepts connections and never answers, only delays that thread: requests
are answered at once, and whatever the thread could not publish (or a process that died
before it did) is published by the reaper of any worker (:func:`service.domain.jobs.reap`).
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Iterable

from celery import Celery

from service.core.config import Settings
from service.worker.tasks import publish_many

__all__ = ["MAX_BATCH", "Publisher"]

log = logging.getLogger(__name__)

#: Most jobs published over one broker connection (a sweep's 400 points fit in one).
MAX_BATCH = 500


class Publisher:
    """A background thread that publishes the tasks of committed jobs, in batches."""

    def __init__(self, app: Celery, settings: Settings) -> None:
        self._app = app
        self._settings = settings
        self._queue: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def publish(self, job_ids: Iterable[str]) -> None:
        """Queue the jobs for publication and return at once (the thread starts on first use)."""
        for job_id in job_ids:
            self._queue.put(job_id)
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(
                    target=self._run, name="armopt-publisher", daemon=True
                )
                self._thread.start()

    def _batch(self) -> tuple[list[str], bool]:
        """The next ids to publish (waiting for the first) and whether to stop after them."""
        first = self._queue.get()
        if first is None:
            return [], True
        batch = [first]
        while len(batch) < MAX_BATCH:
            try:
                job_id = self._queue.get_nowait()
            except queue.Empty:
                break
            if job_id is None:
                return batch, True
            batch.append(job_id)
        return batch, False

    def _run(self) -> None:
        stop = False
        while not stop:
            batch, stop = self._batch()
            if not batch:
                continue
            try:
                publish_many(self._app, self._settings, batch)
            except Exception:  # noqa: BLE001 - e.g. the database is down: the reaper publishes
                log.exception(
                    "publishing %d job(s) failed; the reaper will publish them", len(batch)
                )

    def close(self, timeout: float = 2.0) -> None:
        """Publish what is queued (for at most ``timeout`` s) and stop the thread."""
        with self._lock:
            thread = self._thread
        if thread is None or not thread.is_alive():
            return
        self._queue.put(None)
        thread.join(timeout)
