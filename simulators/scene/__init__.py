"""Pallet scene: the world model with exact ground truth and a physically based camera renderer."""
