"""Layer 1, the contract: what a user sends and gets back, and the words both use.

- :mod:`solver.contract.spec`        the JSON problem spec, validated by pydantic
- :mod:`solver.contract.expression`  the safe parser of the spec's Lagrangian text
- :mod:`solver.contract.result`      the typed result document
- :mod:`solver.contract.status`      one status type for every stage, one table of messages

It imports :mod:`solver.support` only: the spec and the result are readable without the method.
"""
