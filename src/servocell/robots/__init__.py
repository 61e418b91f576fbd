"""Robot models: Denavit-Hartenberg kinematics and robot data."""

from servocell.robots.dh import DHLink, DHRobot, dh_transform

__all__ = ["DHLink", "DHRobot", "dh_transform"]
