"""Diagnosis of a recording against the dynamic model: its fluctuation factor and margin to rattle.

:mod:`.features` (what is measured), :mod:`.grid` (the model run through the same
recorder), :mod:`.fit` (chi-square, interval), :mod:`.verdict` (critical factors, margin,
the report's ``diagnosis``).
"""
