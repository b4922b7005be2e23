"""Simulated autopilots: one ArduPilot-Rover-like MAVLink vehicle per vessel."""
