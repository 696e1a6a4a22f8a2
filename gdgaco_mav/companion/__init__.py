"""companion layer."""
