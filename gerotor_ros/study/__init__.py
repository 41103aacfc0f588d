"""The study's analyses on the model and the simulated rig (no ROS).

:mod:`.sweeps` (``gerotor model run`` / ``sweep``: operating points, speed, fluctuation and
backlash sweeps with their files), :mod:`.rig_runs` (the simulated rig through the replay's
monitoring pipeline, for checks and the diagnosis), :mod:`.checklist` (``gerotor model
checklist``: each finding of the study checked against the model and the rig).
"""
