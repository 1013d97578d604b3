"""The cell's digital twin: one world, and every device simulator acting on it."""
