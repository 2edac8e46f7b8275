"""dobguard: sensorless tool-collision detection for machine-tool feed axes."""

__version__ = "0.1.0"
