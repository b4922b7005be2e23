"""usvlink: the companion-computer side of a MAVLink/Zenoh USV formation fleet."""

__version__ = "0.1.0"
