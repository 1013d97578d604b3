"""Device drivers: one Protocol per device kind and its real implementations."""
