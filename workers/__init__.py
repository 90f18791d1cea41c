"""Model and simulator backends that stages load inside their workers (Ray actors in real runs)."""
