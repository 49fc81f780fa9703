"""Trajectories: desired load trajectories x_d(t), ẋ_d, ẍ_d (pure math, no pydrake).

The Drake source system that publishes one is
:class:`coop_drake.systems.trajectory_source.LoadTrajectorySource`.
"""
