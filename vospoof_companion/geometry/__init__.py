"""Pure geometry: WGS84 to a local plane, and the 2D conformal transform."""
