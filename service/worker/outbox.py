"""Publishing off the request path: the API never waits for the broker.

A submission commits its job rows (``enqueued_at`` empty: the outbox entry) and hands the
ids to the process's :class:`Publisher`, whose thread publishes them in batches over one
broker connection (:func:`service.worker.tasks.publish_many`) and records the publication. A broker
that is down, or accepts connections and never answers, only delays that thread: requests
are answered at once, and whatever the thread could not publish (or a process that died
before it did) is published by the reaper of any worker (:func:`service.domain.jobs.reap`).
Fits the same way: a fit's row without ``enqueued_at`` is its outbox entry
(:func:`service.worker.tasks.publish_fits`, :func:`service.domain.fits.unpublished`).
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Iterable

from celery import Celery

from service.core.config import Settings
from service.worker.tasks import publish_fits, publish_many

__all__ = ["MAX_BATCH", "Publisher"]

log = logging.getLogger(__name__)

#: Most jobs published over one broker connection (a sweep's 400 points fit in one).
MAX_BATCH = 500


#: What the thread publishes: a job id, or a fit's task message (fit id, chain token).
Item = str | tuple[str, str]


class Publisher:
    """A background thread that publishes the tasks of committed jobs and fits, in batches."""

    def __init__(self, app: Celery, settings: Settings) -> None:
        self._app = app
        self._settings = settings
        self._queue: queue.SimpleQueue[Item | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def publish(self, job_ids: Iterable[str]) -> None:
        """Queue the jobs for publication and return at once (the thread starts on first use)."""
        self._put(job_ids)

    def publish_fits(self, messages: Iterable[tuple[str, str]]) -> None:
        """Queue fit task messages (:func:`service.domain.fits.task_message`), as
        :meth:`publish`; those not published are the reaper's (``fits.enqueued_at``)."""
        self._put(messages)

    def _put(self, items: Iterable[Item]) -> None:
        for item in items:
            self._queue.put(item)
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(
                    target=self._run, name="armopt-publisher", daemon=True
                )
                self._thread.start()

    def _batch(self) -> tuple[list[Item], bool]:
        """The next ids to publish (waiting for the first) and whether to stop after them."""
        first = self._queue.get()
        if first is None:
            return [], True
        batch = [first]
        while len(batch) < MAX_BATCH:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is None:
                return batch, True
            batch.append(item)
        return batch, False

    def _run(self) -> None:
        stop = False
        while not stop:
            batch, stop = self._batch()
            if not batch:
                continue
            job_ids = [item for item in batch if isinstance(item, str)]
            messages = [item for item in batch if not isinstance(item, str)]
            try:
                if job_ids:
                    publish_many(self._app, self._settings, job_ids)
                if messages:
                    publish_fits(self._app, self._settings, messages)
            except Exception:  # noqa: BLE001 - e.g. the database is down: the reaper publishes
                log.exception(
                    "publishing %d task(s) failed; the reaper will publish them", len(batch)
                )

    def close(self, timeout: float = 2.0) -> None:
        """Publish what is queued (for at most ``timeout`` s) and stop the thread."""
        with self._lock:
            thread = self._thread
        if thread is None or not thread.is_alive():
            return
        self._queue.put(None)
        thread.join(timeout)
