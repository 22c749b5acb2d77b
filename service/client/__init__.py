"""The lab's Python client of the armopt service (httpx only) and its ``armopt`` commands.

- :mod:`service.client.http`  :class:`Client`: submit, wait, search, fit; ``to_dataframe``
- :mod:`service.client.cli`   ``armopt submit | status | search | project | fit ...``

``from service.client import Client`` is the public entry point.
"""

from service.client.http import DEFAULT_URL, Answer, ApiError, Client, to_dataframe

__all__ = ["DEFAULT_URL", "Answer", "ApiError", "Client", "to_dataframe"]
