"""sitl: the simulated fleet (vessel physics, autopilots, radio) for usvlink."""

__version__ = "0.1.0"
