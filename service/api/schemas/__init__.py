"""Request and response bodies of the HTTP API, one module per resource.

- :mod:`service.api.schemas.jobs`        jobs and results
- :mod:`service.api.schemas.movements`   measured movements
- :mod:`service.api.schemas.similarity`  search, distances and sweeps
"""
