"""The force chain model itself, shared by every method: directions, source terms, stress,
uniform states (numpy only, no PETSc)."""
