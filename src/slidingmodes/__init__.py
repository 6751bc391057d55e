"""slidingmodes: sliding-mode control of constrained mechanical multibody systems."""

__version__ = "0.1.0"
