"""Infrastructure of the service: settings, database, broker, logs, tables.

- :mod:`service.core.config`  the one ``Settings`` class (environment, prefix ``ARMOPT_``)
- :mod:`service.core.db`      engines, sessions, Alembic migrations (``migrations/``)
- :mod:`service.core.tables`  ORM tables: jobs, results, features, movements, fits
- :mod:`service.core.broker`  the Celery broker URL and transport options
- :mod:`service.core.logs`    structured logs
- :mod:`service.core.values`  bounded numbers of the request bodies
"""
