"""Safety: the world-frame audit of every physics step and the sampled-data guard."""
