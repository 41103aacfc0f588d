"""Bag writing and reading through rosbags, offline replay and model comparison (issue 7)."""
