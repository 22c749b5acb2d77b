"""The Celery application, the solver task and the reaper of lost jobs.

The task takes only a job id. It claims the job with a conditional update, runs the solver
with a monitor thread that writes heartbeats and progress back and relays cancel requests,
and stores the result in one transaction. Delivery is at least once (late acks, requeue on
a lost worker process, prefetch 1); a second delivery finds nothing to claim.

A worker that dies outright (the machine, ``kill -9``) leaves its job ``running`` with a
stale heartbeat. Every worker runs a :class:`Reaper` that settles such jobs, re-queueing
them until ``max_attempts``, so no job stays ``running`` forever; the same for a fit whose
inline refinement lost its worker (:func:`service.domain.fits.reap`).

Run a worker with ``armopt worker`` (see :mod:`service.cli`), which sets one BLAS thread per
process before the solver is imported.
"""

from __future__ import annotations

import contextvars
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from celery import Celery, bootsteps, signals
from celery.exceptions import SoftTimeLimitExceeded
from kombu.entity import Queue
from sqlalchemy.orm import Session

import solver
from service.core import broker, logs
from service.core.config import Settings, get_settings
from service.core.db import UNAVAILABLE, session_scope
from service.core.tables import JobState
from service.domain import fits, jobs, search_keys
from service.worker import warmup
from solver.support import budget

__all__ = [
    "TASK_NAME",
    "FIT_TASK_NAME",
    "FitMonitor",
    "advance_fit",
    "publish_fits",
    "broker_queue_length",
    "create_celery",
    "enqueue",
    "publish_many",
    "release_running",
    "run_job",
    "solve_job",
    "celery_app",
]

log = logging.getLogger(__name__)

T = TypeVar("T")

TASK_NAME = "armopt.solve_job"
FIT_TASK_NAME = "armopt.advance_fit"


class Reaper(bootsteps.StartStopStep):
    """Worker bootstep: every ``reap_interval`` seconds, settle jobs whose worker was lost."""

    requires = {"celery.worker.components:Timer"}

    def __init__(self, worker: Any, **kwargs: Any) -> None:
        super().__init__(worker, **kwargs)
        self.tref: Any = None
        self.database_failed_at = -math.inf

    def start(self, worker: Any) -> None:
        settings = get_settings()
        self.tref = worker.timer.call_repeatedly(
            settings.reap_interval, self.sweep, (worker.app, settings), priority=10
        )

    def sweep(self, app: Celery, settings: Settings) -> None:
        """One sweep; running jobs are left alone for ``heartbeat_timeout`` s after the
        database was unreachable, so that their heartbeats, missed meanwhile, resume first.
        A worker that is shutting down sweeps no more: it would publish the jobs it just
        re-queued and take them again while it drains."""
        if _shutting_down.is_set():
            return
        settle = time.monotonic() - self.database_failed_at > settings.heartbeat_timeout
        if not reap_once(app, settings, settle_running=settle):
            self.database_failed_at = time.monotonic()

    def stop(self, worker: Any) -> None:
        if self.tref is not None:
            self.tref.cancel()


class KeyRefresher(bootsteps.StartStopStep):
    """Worker bootstep: every ``key_refresh_interval`` seconds, in a thread of its own (a
    rebuild of a million rows takes minutes), :func:`service.domain.search_keys.refresh_locked`:
    fit the search keys of signatures that have none, refit those that drifted, key the
    rows inserted since; one rebuild at a time across all workers (an advisory lock)."""

    requires = {"celery.worker.components:Timer"}

    def __init__(self, worker: Any, **kwargs: Any) -> None:
        super().__init__(worker, **kwargs)
        self.tref: Any = None
        self.thread: threading.Thread | None = None

    def start(self, worker: Any) -> None:
        settings = get_settings()
        if settings.key_refresh_interval > 0:
            self.tref = worker.timer.call_repeatedly(
                settings.key_refresh_interval, self.tick, (settings,), priority=20
            )

    def tick(self, settings: Settings) -> threading.Thread | None:
        """Start a refresh unless one of this worker still runs; returns its thread."""
        if _shutting_down.is_set() or (self.thread is not None and self.thread.is_alive()):
            return None
        self.thread = threading.Thread(
            target=refresh_keys, args=(settings.database_url,), name="armopt-keys", daemon=True
        )
        self.thread.start()
        return self.thread

    def stop(self, worker: Any) -> None:
        if self.tref is not None:
            self.tref.cancel()


def refresh_keys(url: str) -> list[dict[str, Any]] | None:
    """One :func:`service.domain.search_keys.refresh_locked`, its actions logged; never raises."""
    try:
        reports = search_keys.refresh_locked(url)
    except Exception:  # noqa: BLE001 - a failed refresh is retried at the next tick
        log.exception("search key refresh failed")
        return None
    for report in reports or []:
        if report["action"] != "none":
            log.info("search keys: %s", report)
    return reports


def create_celery(settings: Settings, *, publisher: bool = False) -> Celery:
    """A Celery application configured from ``settings``.

    ``publisher``: the API's application, which only publishes. Its connection attempts
    give up after one quick retry (0.3 s instead of kombu's default of about 6 s; with Redis,
    after a 2 s connect timeout if the server does not answer at all), so that a submission
    never hangs on a broker that is down: the job is stored, and the reaper publishes it
    once the broker is back.
    """
    settings.import_extensions()  # before the pool processes fork: they inherit the registries
    if broker.is_embedded(settings.broker_url):
        broker.install(settings.broker_polling_interval)
    app = Celery("armopt", broker=settings.broker_url, set_as_current=False)
    transport_options: dict[str, Any] = (
        {"max_retries": 1, "interval_start": 0.2, "interval_step": 0.2} if publisher else {}
    )
    if publisher and settings.broker_url.startswith(("redis://", "rediss://")):
        # A Redis that does not answer at all (no refusal either) must not hold a request.
        transport_options.update(socket_connect_timeout=2, socket_timeout=5)
    if settings.broker_url.startswith(("redis://", "rediss://")):
        # Unacked messages return after this long; the reaper usually re-queues sooner.
        transport_options["visibility_timeout"] = int(2 * settings.time_limit)
        if settings.broker_prefix:
            transport_options["global_keyprefix"] = settings.broker_prefix
    app.conf.update(
        task_queues=[Queue(settings.queue)],
        task_default_queue=settings.queue,
        task_routes={
            TASK_NAME: {"queue": settings.queue},
            FIT_TASK_NAME: {"queue": settings.queue},
        },
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        task_ignore_result=True,
        task_soft_time_limit=settings.soft_time_limit,
        task_time_limit=settings.time_limit,
        worker_prefetch_multiplier=1,
        worker_concurrency=settings.worker_concurrency,
        worker_soft_shutdown_timeout=settings.shutdown_timeout,
        worker_hijack_root_logger=False,
        broker_connection_retry_on_startup=True,
        broker_transport_options=transport_options,
        task_serializer="json",
        accept_content=["json"],
    )
    app.steps["worker"].add(Reaper)
    app.steps["worker"].add(KeyRefresher)
    return app


celery_app = create_celery(get_settings())


@signals.worker_init.connect
def _warm_up(**_: Any) -> None:
    """Load the example costs' kernels before the pool forks, so workers are warm for job
    one; on an empty cache compile them in the background instead (:mod:`service.worker.warmup`)."""
    settings = get_settings()
    if settings.warm_up_examples is not None:
        warmup.start(settings.cache_dir, settings.warm_up_examples)


@signals.after_setup_logger.connect
def _structured_logs(logger: logging.Logger | None = None, **_: Any) -> None:
    """Worker logs, Celery's own included: the format of ``ARMOPT_LOG_FORMAT``, with the job id."""
    settings = get_settings()
    logs.configure(settings.log_level, settings.log_format)
    for handler in logger.handlers if logger is not None else ():
        logs.attach(handler, settings.log_format)


#: Set when this worker process starts its shutdown.
_shutting_down = threading.Event()


@signals.worker_shutting_down.connect
def _release_after_timeout(sender: Any = None, **_: Any) -> None:
    """SIGTERM (warm shutdown): running solves get ``shutdown_timeout`` s to finish; then
    their jobs are re-queued, which stops the solves through the cancel path (their next
    heartbeat finds the job no longer theirs), so the worker exits. The re-queued jobs are
    left unpublished: the reaper of the next worker to run publishes them (not this one,
    which would take them again while it drains)."""
    _shutting_down.set()
    settings = get_settings()
    timer = threading.Timer(settings.shutdown_timeout, release_running, (settings, str(sender)))
    timer.daemon = True
    timer.start()


def release_running(settings: Settings, worker: str) -> list[str]:
    """Re-queue the running jobs of ``worker`` (shutting down); returns their ids."""
    try:
        with session_scope(settings.database_url) as session:
            job_ids = jobs.release_worker(session, worker)
    except UNAVAILABLE as exc:  # the reaper re-queues them once their heartbeats stop
        log.warning("could not re-queue the jobs of %s: %s", worker, logs.first_line(exc))
        return []
    for job_id in job_ids:
        log.warning(
            "job %s: %s is shutting down after %g s; re-queued",
            job_id,
            worker,
            settings.shutdown_timeout,
            extra={"job_id": job_id},
        )
    return job_ids


_job_contexts: dict[str, contextvars.Token[str | None]] = {}


@signals.task_prerun.connect
def _enter_job(task_id: str, task: Any, args: Any = None, **_: Any) -> None:
    """Celery's own lines about a solve task (its "succeeded" line) carry the job id too."""
    if task.name == TASK_NAME and args:
        _job_contexts[task_id] = logs.job_id.set(str(args[0]))


@signals.task_postrun.connect
def _leave_job(task_id: str, **_: Any) -> None:
    token = _job_contexts.pop(task_id, None)
    if token is not None:
        logs.job_id.reset(token)


def broker_queue_length(app: Celery, settings: Settings) -> int | None:
    """Messages waiting in the solver queue of the broker; ``None`` if it does not answer."""
    try:
        with app.connection_for_write() as connection:
            connection.ensure_connection(max_retries=1, timeout=2)
            with connection.channel() as channel:
                return int(channel.queue_declare(queue=settings.queue).message_count)
    except Exception:  # noqa: BLE001 - any broker failure means "unknown"
        return None


def _publish(app: Celery, settings: Settings, job_id: str) -> bool:
    try:
        app.send_task(TASK_NAME, args=[job_id], queue=settings.queue, retry=False)
    except Exception as exc:  # noqa: BLE001 - any broker failure leaves the job for the reaper
        log.warning(
            "could not enqueue job %s (%s); the reaper will retry",
            job_id,
            logs.first_line(exc),
            extra={"job_id": job_id},
        )
        return False
    return True


def enqueue(app: Celery, settings: Settings, job_id: str) -> bool:
    """Publish the task of a committed job; ``False`` (logged) if the broker is unreachable.

    An unpublished job stays ``queued`` and is published by the next reaper sweep.
    """
    if not _publish(app, settings, job_id):
        return False
    with session_scope(settings.database_url) as session:
        jobs.mark_enqueued(session, job_id)
    return True


def _send_all(
    app: Celery, settings: Settings, task: str, messages: Sequence[Sequence[str]], countdown: float
) -> int:
    """Publish task messages (their arguments) over one broker connection; returns how many
    were published before a broker failure stopped the batch (logged)."""
    sent = 0
    try:
        with app.producer_or_acquire() as producer:
            for args in messages:
                app.send_task(
                    task,
                    args=list(args),
                    queue=settings.queue,
                    retry=False,
                    countdown=countdown or None,
                    producer=producer,
                )
                sent += 1
    except Exception as exc:  # noqa: BLE001 - any broker failure leaves the rest for the reaper
        log.warning(
            "could not publish %d %s message(s) (%s); the reaper will retry",
            len(messages) - sent,
            task,
            logs.first_line(exc),
        )
    return sent


def publish_many(app: Celery, settings: Settings, job_ids: Sequence[str]) -> list[str]:
    """Publish the tasks of committed jobs over one broker connection, and record their
    publication in one transaction; returns the ids published.

    A broker failure stops the batch: the jobs not published stay without a publication
    time, for the next call or the reaper (the ``jobs`` rows are the outbox).
    """
    published = list(job_ids[: _send_all(app, settings, TASK_NAME, [[i] for i in job_ids], 0.0)])
    if published:
        with session_scope(settings.database_url) as session:
            jobs.mark_enqueued(session, *published)
    return published


def publish_fits(
    app: Celery,
    settings: Settings,
    messages: Sequence[tuple[str, str]],
    countdown: float = 0.0,
) -> list[tuple[str, str]]:
    """Publish fit task messages (fit id, chain token: :func:`service.domain.fits.task_message`)
    after ``countdown`` s, and record their publication; returns those published.

    Those not published (the broker is down) stay without a publication time: the reaper
    publishes them (:func:`service.domain.fits.unpublished`), as it does jobs.
    """
    published = list(messages[: _send_all(app, settings, FIT_TASK_NAME, messages, countdown)])
    if published:
        with session_scope(settings.database_url) as session:
            fits.mark_published(session, published)
    return published


def reap_once(app: Celery, settings: Settings, *, settle_running: bool = True) -> bool:
    """One reaper sweep: settle lost jobs and publish those to run (again).

    Returns ``False`` if the database was unreachable (the next sweep tries again).
    """
    try:
        with session_scope(settings.database_url) as session:
            job_ids = jobs.reap(session, settings, settle_running=settle_running)
            lost = fits.reap(session, settings) if settle_running else []
            unpublished = fits.unpublished(session, settings)
        for job_id in job_ids:
            log.warning("re-enqueueing job %s", job_id, extra={"job_id": job_id})
            enqueue(app, settings, job_id)
        for fit_id, _ in lost:
            log.warning("fit %s: its inline step lost its worker; re-enqueueing", fit_id)
        for fit_id, _ in unpublished:
            log.warning("fit %s: no task message carries it on; publishing one", fit_id)
        publish_fits(app, settings, lost + unpublished)
        republish_lost(app, settings)
    except UNAVAILABLE as exc:
        log.warning("reaper sweep failed: %s", logs.first_line(exc))
        return False
    except Exception:  # noqa: BLE001 - a failed sweep must not stop the worker
        log.exception("reaper sweep failed")
    return True


def republish_lost(app: Celery, settings: Settings) -> list[str]:
    """Publish again the queued jobs whose message the broker lost (e.g. Redis restarted).

    A job still ``queued`` ``requeue_after`` seconds after its publication is suspect;
    if the broker's queue then holds fewer messages than there are queued jobs, messages
    were lost, and the suspects are published again (a duplicate finds nothing to claim).
    Returns the ids published.
    """
    with session_scope(settings.database_url) as session:
        suspects, queued = jobs.stale_queued(session, settings)
    if not suspects:
        return []
    depth = broker_queue_length(app, settings)
    if depth is None or depth >= queued:
        return []
    log.warning(
        "broker holds %d messages for %d queued jobs: publishing %d again",
        depth,
        queued,
        len(suspects),
    )
    published = []
    for job_id in suspects:
        if enqueue(app, settings, job_id):
            published.append(job_id)
    return published


class _Monitor(threading.Thread):
    """Heartbeats, progress and cancel relay of one run, every ``heartbeat_interval`` s."""

    def __init__(self, settings: Settings, claim: jobs.Claim) -> None:
        super().__init__(name=f"monitor-{claim.job_id}", daemon=True)
        self._settings = settings
        self._claim = claim
        self._latest: dict[str, Any] | None = None
        self._done = threading.Event()
        self._halt = False

    def report(self, progress: dict[str, Any]) -> None:
        """Progress callback of the solver: merge the report into the latest progress.

        Merged, so that a shooting report (iteration, residual) keeps the order N that
        parameter optimization reached.
        """
        self._latest = {**(self._latest or {}), **progress}

    @property
    def latest(self) -> dict[str, Any] | None:
        """The latest merged progress report (stage, order, iteration, residual)."""
        return self._latest

    def should_stop(self) -> bool:
        """Cancel check of the solver: a cancel was requested or the job is no longer ours."""
        return self._halt

    def run(self) -> None:
        while not self._done.wait(self._settings.heartbeat_interval):
            job_id = self._claim.job_id
            try:
                with session_scope(self._settings.database_url) as session:
                    cancel = jobs.heartbeat(session, self._claim, self._latest)
            except UNAVAILABLE as exc:  # a missed beat is retried at the next interval
                log.warning(
                    "heartbeat of job %s failed: %s",
                    job_id,
                    logs.first_line(exc),
                    extra={"job_id": job_id},
                )
                continue
            except Exception:  # noqa: BLE001 - the same, but this one is a bug
                log.exception("heartbeat of job %s failed", job_id, extra={"job_id": job_id})
                continue
            if cancel is None or cancel:
                self._halt = True

    def close(self) -> None:
        """Stop the thread and wait for it."""
        self._done.set()
        self.join()


def run_job(settings: Settings, job_id: str, worker: str) -> JobState | None:
    """Claim and run one job; returns its final state, or ``None`` if nothing was claimed."""
    url = settings.database_url
    with session_scope(url) as session:
        claim = jobs.claim(session, job_id, worker)
        if claim is not None and not claim.fresh and jobs.finish_with_reuse(session, claim):
            return JobState.succeeded
    if claim is None:
        log.info("job %s is not queued (delivered twice, cancelled or done): skipped", job_id)
        return None
    token = logs.job_id.set(job_id)
    try:
        return _run_claimed(settings, claim, worker)
    finally:
        logs.job_id.reset(token)


def _run_claimed(settings: Settings, claim: jobs.Claim, worker: str) -> JobState | None:
    job_id = claim.job_id
    log.info("job %s: attempt %d on %s", job_id, claim.attempt, worker)
    monitor = _Monitor(settings, claim)
    monitor.start()
    try:
        document = solver.solve_spec(
            solver.ValidatedSpec.stored(claim.spec),  # checked at submission: parsed only
            control=solver.Control(progress=monitor.report, should_stop=monitor.should_stop),
            cache_dir=settings.cache_dir,
        )
        # The monitor keeps beating while the result is stored (retried through an outage).
        return _store(settings, lambda session: jobs.finish(session, claim, document))
    except UNAVAILABLE:
        raise  # the database stayed away: the job is left to the reaper
    except budget.BudgetExceeded as exc:  # stopped while its kernels were generated
        if exc.cancelled:  # or the run lost its claim: then nothing is closed
            return _store(settings, lambda session: jobs.cancelled(session, claim))
        message = f"solver.time_limit of {exc.seconds:g} s exceeded during kernel generation"
    except SoftTimeLimitExceeded:
        message = f"time limit of {settings.soft_time_limit:g} s exceeded"
    except ValueError as exc:  # a spec that validates but cannot be solved
        log.warning(
            "job %s cannot be solved: %s",
            job_id,
            logs.first_line(exc),
            exc_info=True,
            extra={"job_id": job_id},
        )
        message = jobs.user_message(exc)
    except ArithmeticError:  # overflow, division by zero: a solve gone numerically wrong
        log.exception("job %s: numerical failure", job_id, extra={"job_id": job_id})
        message = "numerical failure: overflow or division by zero"
    except Exception:
        log.exception("job %s crashed", job_id, extra={"job_id": job_id})
        message = "internal error (the worker's log has the details, under this job's id)"
    finally:
        monitor.close()
    latest = monitor.latest
    if latest:
        message += " (last progress: " + ", ".join(f"{k}={v}" for k, v in latest.items()) + ")"
    log.warning("job %s failed: %s", job_id, message)
    failed = _store(settings, lambda session: jobs.fail(session, claim, message, progress=latest))
    return JobState.failed if failed else None


def _store(settings: Settings, write: Callable[[Session], T]) -> T:
    """Run ``write`` in a transaction, retrying while the database is unreachable.

    A solve that took minutes is not thrown away for a database restart: the write is
    retried with backoff (0.5 s doubling to 5 s) for ``store_retry_timeout`` seconds, after
    which the error propagates and the job, still ``running`` without heartbeats, is
    re-queued by the reaper.
    """
    deadline = time.monotonic() + settings.store_retry_timeout
    delay = 0.5
    while True:
        try:
            with session_scope(settings.database_url) as session:
                return write(session)
        except UNAVAILABLE as exc:
            if time.monotonic() + delay > deadline:
                raise
            log.warning(
                "database unavailable (%s); retrying in %.1f s", logs.first_line(exc), delay
            )
            time.sleep(delay)
            delay = min(2 * delay, 5.0)


@celery_app.task(name=TASK_NAME, bind=True)
def solve_job(self: Any, job_id: str) -> str | None:
    """Celery task: run the job ``job_id`` (see :func:`run_job`)."""
    state = run_job(get_settings(), job_id, self.request.hostname or "worker")
    return None if state is None else state.value


class FitMonitor(threading.Thread):
    """Heartbeats of a fit's refinement every ``heartbeat_interval`` s; :meth:`should_stop`
    turns true once the fit is cancelled (or finished) or the run lost its claim."""

    def __init__(self, settings: Settings, fit_id: str, claim: str) -> None:
        super().__init__(name=f"fit-monitor-{fit_id}", daemon=True)
        self._settings, self._fit_id, self._claim = settings, fit_id, claim
        self._done = threading.Event()
        self._halt = threading.Event()

    def should_stop(self) -> bool:
        return self._halt.is_set()

    def run(self) -> None:
        while not self._done.wait(self._settings.heartbeat_interval):
            try:
                with session_scope(self._settings.database_url) as session:
                    alive = fits.beat(session, self._fit_id, self._claim)
            except UNAVAILABLE as exc:  # a missed beat is retried at the next interval
                log.warning("heartbeat of fit %s failed: %s", self._fit_id, logs.first_line(exc))
                continue
            if not alive:
                self._halt.set()

    def close(self) -> None:
        self._done.set()
        self.join()


def _inline(settings: Settings, fit_id: str, claim: str) -> fits.Step:
    """The fit's inline step under its claim, outside any transaction, beating: the
    residual fit of ``start`` (whose kernels may take long to compile), or the refinement,
    which stops between inner solves once the fit is cancelled."""
    monitor = FitMonitor(settings, fit_id, claim)
    monitor.start()
    try:
        with session_scope(settings.database_url) as session:
            inputs = fits.inline_inputs(session, fit_id)
        if inputs is None:
            _store(settings, lambda session: fits.release(session, fit_id, claim))
            return fits.Step([], None)
        phase, body, movement, data = inputs
        with budget.limited(should_stop=monitor.should_stop):  # kernel generation stops too
            if phase == "start":
                computed = fits.residual(body, movement)
            else:
                weights, refinement, error = fits.refine(body, movement, data, monitor.should_stop)
    except (fits.FitStopped, budget.BudgetExceeded):
        log.info("fit %s: inline step stopped (cancelled, or its claim was lost)", fit_id)
        _store(settings, lambda session: fits.release(session, fit_id, claim))
        return fits.Step([], None)
    finally:
        monitor.close()
    if phase == "start":
        return _store(settings, lambda session: fits.start(session, fit_id, claim, computed))
    return _store(
        settings,
        lambda session: fits.predict(session, fit_id, claim, weights, refinement, error),
    )


@celery_app.task(name=FIT_TASK_NAME, bind=True)
def advance_fit(self: Any, fit_id: str, token: str | None = None) -> str | None:
    """Celery task: one step of the fit ``fit_id`` (:func:`service.domain.fits.advance`) of
    the task chain ``token``; publishes the jobs it created and itself again with a
    countdown while the fit is unfinished, so that no worker process ever waits on other
    jobs. A step that raises fails the fit with the reason (the database being away
    excepted: the reaper carries the fit on)."""
    settings = get_settings()
    worker = self.request.hostname or "worker"
    if token is None:  # a message published before fits had task chains
        token = _store(settings, lambda session: fits.adopt(session, fit_id))
    try:
        step = _store(settings, lambda session: fits.advance(session, fit_id, worker, token))
        if step.claim is not None:
            step = _inline(settings, fit_id, step.claim)
    except UNAVAILABLE:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure ends the fit, with its reason
        log.exception("fit %s: its step failed", fit_id)
        reason = (
            f"{type(exc).__name__}: {logs.first_line(exc)}"
            if isinstance(exc, ValueError | ArithmeticError)
            else "internal error (the worker's log has the details, under this fit's id)"
        )
        message = f"the fit task failed: {reason}"
        _store(settings, lambda session: fits.fail(session, fit_id, message))
        return "failed"
    publish_many(self.app, settings, step.to_enqueue)  # the rest: the reaper's
    if step.again is not None and token is not None:
        publish_fits(self.app, settings, [(fit_id, token)], step.again)
        return "running"
    return "done"
