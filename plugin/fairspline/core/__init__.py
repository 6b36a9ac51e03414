"""The numeric core: numbers in, numbers out (numpy and scipy only; no files, no pymeshlab, no printing).

Inner to outer: :mod:`.bspline` (the basis of any degree and its exact energy integrals),
:mod:`.energies`, :mod:`.banded` (linear algebra), :mod:`.solvers` (1-D systems, the separable grid
passes of eq. 24 and the joint 2-D solve with missing cells), :mod:`.search` (the least segments
meeting a tolerance), :mod:`.parameterize` (parameters and additional data points), then the public
fits :mod:`.curves` and :mod:`.surfaces`, and :mod:`.curvature`, :mod:`.tessellate`, :mod:`.colour`.
"""

__version__ = "0.1.0"  # the package's; here so that every layer can name it (setup.cfg reads it)
