# The camera in the flange frame (mm): the digital twin's hand-eye transform (simulators/cell/world.py).
T_tool_camera:
  - [1.0, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 90.0]
  - [0.0, 0.0, 1.0, 60.0]
  - [0.0, 0.0, 0.0, 1.0]
