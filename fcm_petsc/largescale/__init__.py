"""The large-scale method: the constitutive relation of the chain equations (a Chapman–Enskog
expansion about a uniform state, :mod:`.expansion`), its constants and character
(:mod:`.constants`), its boundary conditions (:mod:`.boundaries`), and the large-scale
equations solved on a grid.  The derivation and the numbers: ``docs/constitutive.md``."""
