"""The solve driver: solver options and their resolved configuration, Newton (SNES), load
continuation, grid sequencing, the direct fallback, PETSc log events."""
