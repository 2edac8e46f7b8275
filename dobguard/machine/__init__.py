"""The three-axis machine: part programs in G-code (``gcode``), their plan into the NC's path table
(``planner``)."""
