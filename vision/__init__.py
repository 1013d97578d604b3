"""Vision computation for the wicket cell: numpy arrays in, frozen dataclasses out, no device I/O."""
