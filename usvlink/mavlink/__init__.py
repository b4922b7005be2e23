"""MAVLink: the one codec both sides use (scalings, mode numbers, a datagram parser)."""
