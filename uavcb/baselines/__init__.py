"""Non-learning references: geometric formations (LAA, RAA) and per-task optimisers."""
