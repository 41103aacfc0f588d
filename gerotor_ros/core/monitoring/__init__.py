"""The one monitoring pipeline the live nodes and the offline replay share (no ROS).

:mod:`.config` (the monitors' parameter specs and typed settings), :mod:`.sequencer`
(stamped blocks placed in the sample stream: gaps, held frames, segments), :mod:`.chain`
(the per-channel order-tracking and TSA chain), :mod:`.alarms` (alarm rules),
:mod:`.sensor_checks` (flat, clipped, spiky channels), :mod:`.baseline` (healthy levels
per speed), the three processors, :mod:`.pipeline` (all of them on a recorded stream, with
summaries) and :mod:`.warmup` (compiles the kernels).

The processors, one per monitor (:mod:`.tsa_processor`, :mod:`.band_processor`,
:mod:`.alarm_processor`), are built from (parameters, StreamInfo); the ``tsa``,
``band_rms`` and ``detector`` nodes wrap one each and the offline replay runs the same
three on a bag. Each takes the events of a
:class:`~gerotor_ros.core.monitoring.sequencer.BlockSequencer` (blocks with their stream
index, gaps) and returns what became complete, with stream indices; the caller turns
indices into stamps with the sequencer and publishes or accumulates.
"""
