"""Zenoh bus between vessels: key expressions, payload codec, sessions."""
