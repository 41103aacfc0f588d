# diagnostic_aggregator analyzers for the gerotor graph (not a gerotor node's parameters):
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file config/diagnostics/aggregator.yaml
# rqt_robot_monitor or Foxglove's Diagnostics panels then show them grouped under /Gerotor.
analyzers:
  ros__parameters:
    path: Gerotor
    alarms:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Alarms
      expected: ['gerotor/cavitation', 'gerotor/backlash_impact']
    sensors:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Sensors
      startswith: ['gerotor/sensor/']
    nodes:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Nodes
      expected: ['gerotor/tsa', 'gerotor/band_rms', 'gerotor/detector']
      contains: ['gerotor/recorder', 'gerotor/sim_rig', 'gerotor/daq', 'gerotor/encoder',
                 'gerotor/player', 'gerotor/foxglove']
