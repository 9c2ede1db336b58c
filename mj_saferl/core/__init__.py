"""The paper's arithmetic: the compiled kernel (the one implementation) and its NumPy-facing wrappers
(dynamics, basis, potential, critic, controller)."""
