"""The dynamic model of the input gear -> idle gear -> output gear train with a gerotor load.

Modules, from the ground up: :mod:`.params` (the parameter set), :mod:`.gears` (involute
geometry, mesh stiffness, ISO 1328 errors), :mod:`.profile` (reference speed), :mod:`.kernel`
(packed layout and the compiled RK4 kernel), :mod:`.train` (derived tables),
:mod:`.simulator` (streaming simulator, static equilibrium, DOP853 reference), then the
study's analyses (:mod:`.analysis`) and the critical fluctuation factors (:mod:`.critical`).
Nothing is re-exported here, so that reading the parameter set does not load numba.
"""
