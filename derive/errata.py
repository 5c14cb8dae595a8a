"""Placeholder until the errata issue: no errata files are emitted yet."""

from __future__ import annotations


def errata_files() -> dict[str, str]:
    """Files for the machine-checked review (none yet)."""
    return {}
