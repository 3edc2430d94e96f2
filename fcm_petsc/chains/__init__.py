"""The six-direction chain equations on the triangular lattice: geometry, the distributed
lattice (the one serial/parallel seam), the problem's data, the lattice scheme's residual and
Jacobian, its multigrid, and the checks of a chain solution."""
