"""A method with its own options: every robot stands still, or creeps towards its goal
(``method = "userext.brake:Brake"``; options in the ``[method]`` table, e.g. ``creep = 0.2``)."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BrakeOptions:
    """Brake's options ([method] table, --set method.creep=0.2, Config(method_options={"creep": 0.2}))."""

    creep: float = 0.0  # m/s: forward speed towards the goal (0: u = 0, every robot stands still)

    def __post_init__(self):
        if not 0.0 <= self.creep <= 1.0:
            raise ValueError(f"creep: got {self.creep!r}, expected 0 to 1 m/s")


class Brake:
    """stands still (u = 0), or creeps towards the goal at the option creep"""

    needs_vmax = False
    Options = BrakeOptions  # mj_saferl checks the [method] table against it and passes it as setup.options

    def __init__(self, setup):
        self.goals = np.asarray(setup.goals, dtype=float)
        self.creep = setup.options.creep
        self.calls = 0

    def control(self, t, positions, headings, velocities, active):
        self.calls += 1
        u = np.zeros((len(self.goals), 2))
        if self.creep > 0:
            err = self.goals - np.nan_to_num(np.asarray(positions, dtype=float))
            dist = np.maximum(np.linalg.norm(err, axis=1), 1e-9)
            if headings is None:  # integrator: velocity along the goal direction
                u = self.creep * err / dist[:, None]
            else:  # unicycle: forward speed, no turn
                u[:, 0] = self.creep
        return u

    def summary(self):
        return {"calls": self.calls, "creep": self.creep}
