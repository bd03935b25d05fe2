"""The compiled numerics: the declared layout of the state and parameter vectors, the
expander's right-hand side (``kernel``) built from ``rvmodel.physics``, and the step loops
(``bdf``, the default, and ``rosenbrock``) that integrate one revolution."""
