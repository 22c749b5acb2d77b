"""The queue's side: Celery tasks, the outbox that publishes them, the kernels' warm-up.

- :mod:`service.worker.tasks`   Celery app, ``solve_job(job_id)``, the reaper of lost jobs
- :mod:`service.worker.outbox`  publishes queued work after its transaction commits
- :mod:`service.worker.warmup`  compiles the kernels of the examples before a worker serves
"""
