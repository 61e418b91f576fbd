"""Robot models as data: one file per robot (DH table plus dynamic parameters, SI units)."""
