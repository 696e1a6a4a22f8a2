"""mission layer."""
