"""Request and response bodies of the HTTP API, one module per resource.

- :mod:`service.api.schemas.jobs`        jobs and results
- :mod:`service.api.schemas.movements`   measured movements
- :mod:`service.api.schemas.similarity`  projections and search
- :mod:`service.api.schemas.sweeps`      parameter sweeps
- :mod:`service.api.schemas.fits`        fits of cost mixtures
- :mod:`service.api.schemas.health`      probes and example specs
"""
