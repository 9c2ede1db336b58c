"""Activation functions phi_i of the critic (14): second-order polynomials of z~_i.

``QuadraticBasis(n)`` holds the monomials z_a z_b, a <= b, in row-major order; for n = 2 that
is [x~^2, x~ y~, y~^2] (3 terms), for the unicycle's n = 4 it is 10 terms.
The compiled kernel writes these terms out per model (mj_saferl.kernel); this class is the
NumPy form the tests check it against.
"""

from __future__ import annotations

import numpy as np


class QuadraticBasis:
    """phi: (N, n) -> (N, eta) and its Jacobian dphi/dz: (N, eta, n)."""

    def __init__(self, n: int):
        if n < 1:
            raise ValueError(f"basis state size n: got {n}, expected >= 1")
        self.n = n
        a, b = np.triu_indices(n)
        self.a, self.b = a, b
        self.eta = len(a)
        # labels such as "x~^2", used by figures and logs
        names = ["x", "y", "c", "s"] if n == 4 else (["x", "y"] if n == 2 else [f"z{k}" for k in range(n)])
        # one-hot maps from term k to its two factors: dphi^T W = (W * z_b) E_a + (W * z_a) E_b
        self._Ea = np.eye(n)[a]
        self._Eb = np.eye(n)[b]
        self.labels = tuple(f"{names[i]}^2" if i == j else f"{names[i]}{names[j]}" for i, j in zip(a, b))

    def identity_weights(self) -> np.ndarray:
        """(eta,) the W with W^T phi(z~) = ||z~||^2: the integrator's optimal W* = [1, 0, 1] (V* = ||z~||^2,
        u* = -z~ for z~' = u and cost ||z~||^2 + ||u||^2). For the unicycle these weights are NOT optimal
        (method ``potential-optimal`` uses them for both; see docs/learning.md)."""
        return (self.a == self.b).astype(float)

    def phi(self, z: np.ndarray) -> np.ndarray:
        return z[:, self.a] * z[:, self.b]

    def dphi(self, z: np.ndarray) -> np.ndarray:
        """d phi_k / d z_l, shape (N, eta, n)."""
        N = z.shape[0]
        J = np.zeros((N, self.eta, self.n))
        k = np.arange(self.eta)
        J[:, k, self.a] += z[:, self.b]
        J[:, k, self.b] += z[:, self.a]
        return J

    def grad_value(self, z: np.ndarray, W: np.ndarray) -> np.ndarray:
        """dphi(z)^T W, shape (N, n): the gradient of V^ = W^T phi (19), without forming dphi."""
        return (W * z[:, self.b]) @ self._Ea + (W * z[:, self.a]) @ self._Eb
