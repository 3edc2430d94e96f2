"""The paper's small-scale method: Monte-Carlo force chains on the scene's lattice.

Chains are quanta of density 1/Ω that move one edge per step along their direction, split
with probability h (lengths in mean free paths) into the two directions at ±60°, and merge in
pairs 120° apart with probability h φ0 / Ω; the boundaries inject them with the scene's
densities and the walls reflect them.  The ensemble mean obeys the ``explicit`` lattice
scheme (θ = 0) of the chain equations, exactly for splitting alone and up to the mean-field
closure of the merging product otherwise; the fluctuations and the distribution of the force
on a node are what the continuum cannot give.  ``docs/monte-carlo.md`` derives and measures
it; ``fcm-mc`` (:mod:`fcm_petsc.app.mc_cli`) runs it.

Pure numpy and mpi4py (realisations spread over the ranks), h5py for the output: no PETSc.
"""
