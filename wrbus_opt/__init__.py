"""wrbus_opt: cold-wave robustness planning for battery-electric bus timetables."""

__version__ = "0.1.0"
