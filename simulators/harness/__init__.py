"""Harnesses that drive the cell on the digital twin for the demo, the benches and the tests: one
pallet run, the daemon as a service beside the twin, the fault matrix, the demo's report."""
