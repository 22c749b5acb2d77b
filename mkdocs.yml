site_name: armopt
site_description: Optimal human arm movements by the hybrid method of Biess, Nagurka & Flash (2006), as a solver, a REST service and a similarity search.
docs_dir: docs
site_dir: var/site
# Offline: the built-in theme and search, no fonts or scripts from elsewhere.
theme:
  name: readthedocs
  navigation_depth: 3
strict: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
nav:
  - Home: index.md
  - Tutorials:
      - From a recording to a cost mixture: tutorials/recording-to-mixture.md
      - Your own cost: tutorials/your-own-cost.md
  - Guide:
      - The command line: guide/cli.md
      - The problem spec: guide/spec.md
      - The result document: guide/result.md
      - What E_max measures: guide/emax.md
      - Verdicts: guide/verdicts.md
      - "Verdicts, second round: conjugate points, quadrature, E_max": verdicts.md
      - The HTTP API: guide/http.md
      - Similar movements and measured data: guide/similarity.md
      - "Recordings: lab files in, measured movements out": recordings.md
      - Segmentation, plane and lengths of a recording: segmentation.md
      - Fitting cost mixtures: guide/fitting.md
      - "Fit verdicts: when a fit does not explain the movement": fit-verdicts.md
      - The dashboard: guide/dashboard.md
      - Running in production: guide/production.md
      - Configuration: guide/configuration.md
      - Reliability, access and observability: guide/reliability.md
      - How it works: guide/how-it-works.md
      - "Extending: a model, a cost, a basis": extending.md
      - Benchmarks: guide/benchmarks.md
      - Search at scale: search-scaling.md
  - "Three-dimensional reaching: the 4-DOF arm": arm4.md
  - Design: design.md
  - "Speed: the first solve, the cache, threads": speed.md
  - "Hardening: budgets, fits that cannot stick": hardening.md
  - API reference:
      - solver: reference/solver.md
      - solver layers: reference/solver-layers.md
      - service client: reference/client.md
