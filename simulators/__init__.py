"""The cell's digital twin: world model, renderer and protocol servers."""
