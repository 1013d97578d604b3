"""The gripper pitch axis' servo drive (CiA 402 over Modbus TCP), simulated."""
