"""Analysis of an identified response model around an operating point.

``linear`` finds the equilibrium of the model set for given inputs, linearises it there (the
Jacobian of every output's polynomial in each lagged output and input) and reads the linear
model's poles, time constants, damping ratios, static gains and stability; ``step`` runs the
(nonlinear) model's step response from the equilibrium; ``plot`` draws it.
"""

PUBLISHED = ("plugins.narmax.analysis.linear", "plugins.narmax.analysis.step")
