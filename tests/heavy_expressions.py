"""User Lagrangians too complex to derive: the texts of the hardening issue, shared by the
solver's and the service's tests of the complexity budgets."""

from __future__ import annotations

__all__ = ["ARM4_M6", "sine_product"]

#: The sixth hand derivatives on arm4 (d6x alone takes 34 s to derive, the kernels hours).
ARM4_M6 = "d6x**2 + d6y**2 + d6z**2"


def sine_product(factors: int, groups: int = 10) -> str:
    """``d3q1**2 + d3q2**2 +`` a product of ``factors`` sines, in parenthesized groups (a
    flat product nests deeper than MAX_DEPTH): the text of the issue, about 1.6 KB for 100."""
    sines = [f"sin({0.5 + 0.01 * i:.2f}*q1+q2)" for i in range(factors)]
    size = max(1, factors // groups)
    grouped = ["(" + "*".join(sines[i : i + size]) + ")" for i in range(0, factors, size)]
    return "d3q1**2+d3q2**2+" + "*".join(grouped)
