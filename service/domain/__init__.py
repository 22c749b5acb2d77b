"""The service's domain: what jobs, fits, movements and the search do, as SQL and solver calls.

- :mod:`service.domain.jobs`         every state transition of a job, as conditional SQL updates
- :mod:`service.domain.features`     coefficient vectors of a result, with their basis signature
- :mod:`service.domain.search`       nearest movements by d_AB
- :mod:`service.domain.search_keys`  the fitted search keys and their partitions
- :mod:`service.domain.sweeps`       parameter sweeps
- :mod:`service.domain.movements`    measured movements and their projections
- :mod:`service.domain.recordings`   motion-capture files read into samples
- :mod:`service.domain.fits`         inverse optimal control jobs
"""
