"""stepclimb_ros: configuration-based wheel control for step-climbing vehicles (Chugo et al.)."""

__version__ = "0.1.0"
