"""The one monitoring pipeline the live nodes and the offline replay share (no ROS).

:mod:`.sequencer` places stamped blocks in the sample stream (gaps, held frames, segments);
:mod:`.processors` hold the tsa, band and alarm processing built from (parameters,
StreamInfo); :mod:`.pipeline` runs all of them on a recorded stream and sums the results.
"""
