"""The wicket cell controller."""
