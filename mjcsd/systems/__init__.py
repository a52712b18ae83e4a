"""Plants: one module per simulated system (MJCF from assets/, parameters, faults, sensing)."""
