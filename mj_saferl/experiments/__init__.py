"""Experiments: one episode, campaigns, method comparisons and per-episode metrics."""
