"""Subcommands of ``retarget-ros`` that drive the algorithm pipeline (fit-human, map-kinematic,
convert, perform, demo)."""

from __future__ import annotations


def add_parsers(sub) -> None:
    """Registered by cli.build_parser."""
