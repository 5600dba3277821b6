"""rem2d-mj."""
