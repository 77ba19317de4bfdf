"""Model files: one reader of a model zip (no unpickling), atomic saves, safe loads, per-UAV export."""
