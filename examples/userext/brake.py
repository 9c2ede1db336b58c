"""A method: every robot commands u = 0 (``method = "userext.brake:Brake"``)."""
import numpy as np


class Brake:
    """stands still: u = 0"""

    needs_vmax = False

    def __init__(self, setup):
        self.n = len(setup.goals)
        self.calls = 0

    def control(self, t, positions, headings, velocities, active):
        self.calls += 1
        return np.zeros((self.n, 2))

    def summary(self):
        return {"calls": self.calls}
