"""Registered control schemes, selectable by name in the CLI, scenario files and the API."""

from __future__ import annotations

#: scheme name -> one-line description. The AFC family is added by later work.
SCHEMES: dict[str, str] = {
    "pid": "Cascaded PID, Table 4 gains, Simulink parallel form (paper III.A)",
}


def describe_schemes() -> str:
    """One line per scheme: name and description."""
    width = max(len(k) for k in SCHEMES)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in SCHEMES.items())
