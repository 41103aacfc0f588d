"""The one monitoring pipeline the live nodes and the offline replay share (no ROS).

:mod:`.config` (the monitors' parameter specs and typed settings), :mod:`.sequencer`
(stamped blocks placed in the sample stream: gaps, held frames, segments), :mod:`.chain`
(the per-channel order-tracking and TSA chain), :mod:`.alarms` (alarm rules and sensor
checks), :mod:`.baseline` (healthy levels per speed), the three processors built from
(parameters, StreamInfo): :mod:`.tsa_processor`, :mod:`.band_processor`,
:mod:`.alarm_processor`; :mod:`.pipeline` runs all of them on a recorded stream and sums
the results; :mod:`.warmup` compiles the kernels.
"""
