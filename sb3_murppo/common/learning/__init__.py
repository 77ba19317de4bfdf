"""Rollout and learning: the shared rollout loop, the buffer, the loss pieces, the argument checks, the episode
metrics, the training output and the warm start."""
