"""The doors: pymeshlab (:mod:`.pymeshlab`), the ``fairspline`` command (:mod:`.cli`), many scans on
local processes or Dask (:mod:`.batch`) and the MeshLab bridge (:mod:`.bridge`).  They translate
arguments and results and compute nothing."""
