"""Logs: MCAP recording, reading, replay and recovery."""
