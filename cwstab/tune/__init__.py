"""``cwstab tune``: optuna over the design settings, scored on scenarios, a stability grid and an ensemble."""
