"""Exports users open in their own tools: LeRobot v3 datasets, MCAP for Foxglove, HTML reports."""
