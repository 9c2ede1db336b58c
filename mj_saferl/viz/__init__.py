"""Visualisation: offscreen MP4s and the paper's figures."""
