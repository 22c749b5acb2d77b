"""The tutorials run with the test session's kernel cache (tests/conftest.py)."""

from tests.conftest import KERNEL_CACHE

__all__ = ["KERNEL_CACHE"]
