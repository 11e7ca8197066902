"""`vospoof-companion check`: the preflight, one line per check with what to change."""
