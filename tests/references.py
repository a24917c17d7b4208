"""Reference values that several test files compare with, each defined once with its source.

BLADE_LAMBDA: the rightmost eigenvalue of the paper's blade in open loop (slender model,
U = 0, the semi-discrete operator with d switched off). No closed form exists; its source is the
Chebyshev grids nx = 16 ... 128, which agree to 1e-8 (docs/convergence.md, the table
``lambda_ref``), with the upwind grid converging to it at first order
(tests/test_convergence.py::test_blade_spectrum_upwind_first_order).
"""

BLADE_LAMBDA = 7.2262876
