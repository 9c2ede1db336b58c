"""A user's extensions of mj_saferl, outside the package: a robot type, a scenario and a method, each named by
import path (``dynamics = "userext.drifter:ROBOT"``, ``scenario = "userext.ring:layout"``,
``method = "userext.brake:Brake"``) with ``examples/`` on the Python path. See CONTRIBUTING.md."""
