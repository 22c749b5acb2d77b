"""armopt.service: the solver as a REST service with a job queue and SQL storage.

Map of the package (docs/design.md sections 2 and 5):

- :mod:`service.core.config`    the one ``Settings`` class (environment, prefix ``ARMOPT_``)
- :mod:`service.core.db`        engines, sessions, Alembic migrations (``migrations/``)
- :mod:`service.core.tables`    ORM tables: jobs, results, features
- :mod:`service.domain.jobs`      every state transition of a job, as conditional SQL updates
- :mod:`service.domain.features`  coefficient vectors of a result, with their basis signature
- :mod:`service.worker.tasks`     Celery app, ``solve_job(job_id)``, the reaper of lost jobs
- :mod:`service.api`       FastAPI app factory, routers, problem+json errors
- :mod:`service.cli`       ``armopt serve | worker | migrate | run``
"""
