"""A PLC on Modbus TCP: the register image of docs/plc-interface.md and the line it runs."""
