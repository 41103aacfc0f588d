"""The simulated test rig: the dynamic model behind a DAQ's sensor chain.

Accelerometers, microphone, tach and encoder, as the sim_rig node and the ROS-free rig runs
(replay model, diagnosis grid, study checks) use it.
"""
