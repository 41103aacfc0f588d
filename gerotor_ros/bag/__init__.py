"""Bags: writing and reading rosbag2 directories through rosbags, offline replay, reports.

Nothing here imports rclpy: bags are read and written with ``rosbags`` (and ``mcap`` for
recovering a bag whose writer was killed before it could finish).
"""
