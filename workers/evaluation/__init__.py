"""Trajectory metrics of the ComPose paper and the ``compose eval`` report."""
