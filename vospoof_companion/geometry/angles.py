"""Angles in degrees."""

from __future__ import annotations


def wrap_deg(deg: float) -> float:
    """`deg` in [-180, 180): the signed difference of two headings is `wrap_deg(b - a)`."""
    return (deg + 180.0) % 360.0 - 180.0
