# The cell of the digital twin (`wicket-cell sim cell`), everything on 127.0.0.1 inside its private
# network namespace. Paths are relative to this file; lengths in mm, angles in deg, times in s.
devices:
  robot: {host: 127.0.0.1, model: ur10e}
  plc: {host: 127.0.0.1, port: 502, base: 0}
  camera: {kind: gige, address: 127.0.0.1, packet_size: 8192}
  pitch_axis: {host: 127.0.0.1, port: 1502}  # the servo drive that sets the finger spacing (docs/pitch-axis.md)
camera_file: camera-8mm.yaml
hand_eye_file: hand-eye-twin.yaml
recipes: ../recipes

# The pallet frame (a corner of its floor, x along the long side, z up) in the robot's base frame.
T_base_pallet:
  - [1.0, 0.0, 0.0, -565.0]
  - [0.0, 1.0, 0.0, 300.0]
  - [0.0, 0.0, 1.0, -500.0]
  - [0.0, 0.0, 0.0, 1.0]

pallet: {inner_mm: [1130.0, 730.0], wall_height_mm: 250.0, transit_clearance_mm: 200.0, layer_height_mm: 80.0}

# The gripping point when the pins hang on the conveyor's holders: tool z down, fingers along x,
# tool y toward the robot so that the wicket's long side (opposite the tool's y) points out.
T_base_place:
  - [-1.0, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, -600.0]
  - [0.0, 0.0, -1.0, -75.0]
  - [0.0, 0.0, 0.0, 1.0]

# What the conveyor's holders take, from their drawing: a pin's top within 10 mm of its hook across and
# 15 mm in height, leaning at most 15 deg; each release is planned within these less the margins, and a
# wicket no release hangs so is left on the pallet with its reason (docs/controller.md, "The release").
holders: {capture_mm: 10.0, height_mm: 15.0, max_tilt_deg: 15.0, margin_mm: 2.0, margin_deg: 2.0}

reference_marker:
  dictionary: DICT_4X4_250
  id: 249
  size_mm: 60.0
  T_pallet_marker:
    - [1.0, 0.0, 0.0, -15.0]
    - [0.0, 1.0, 0.0, -15.0]
    - [0.0, 0.0, 1.0, 250.0]
    - [0.0, 0.0, 0.0, 1.0]
  tolerance_mm: 2.0
  tolerance_deg: 0.5

# timeout_s: the twin's camera sends a frame once it is rendered, about a second after the trigger here and
# seconds on a slow or busy machine (a real camera's comes within some 40 ms); 10 s leaves that room.
capture: {first_distance_mm: 650.0, second_distance_mm: 300.0, close_up_tilt_deg: 25.0, exposure_us: 10000.0, gain: 0.0, timeout_s: 10.0, light_output: 0}

gripper:
  close_output: 0
  capture_tolerance_mm: 5.0
  axis_tolerance_deg: 10.0
  # Kept off the tolerances when a grip is planned: what the grip may be off its plan (measurement, calibration
  # and motion together). On the twin the fingers stood 0.5-0.7 mm (one sd per axis, 1.7 mm at most) from
  # the planned offsets to their pins (56 fingers, `wicket-cell bench cell --seeds 1000-1009`, docs/benchmarks.md):
  # 2 mm is some 3 sd of that (with 0.5 mm the same bench made 2 one-pin grips, with 2 mm none).
  capture_margin_mm: 2.0
  axis_margin_deg: 0.5
  # A real gripper's sensors answer its valve within a second. The twin's answer comes from a simulator that
  # shares the machine's cores with the cell (the world's threads, the UR simulator's RTDE stream): on a loaded
  # machine it has lagged the valve by more than a second of wall time, and a grip the twin made was let go as
  # not verified and dropped. 5 s bounds the wait for that event, not the gripper's speed.
  close_timeout_s: 5.0
  open_timeout_s: 5.0
  mass_kg: 1.5
  cog_mm: [0.0, 0.0, 90.0]
  T_flange_tcp:
    - [1.0, 0.0, 0.0, 0.0]
    - [0.0, 1.0, 0.0, 0.0]
    - [0.0, 0.0, 1.0, 180.0]
    - [0.0, 0.0, 0.0, 1.0]

# joint_rad_s is the leading joint's speed: the UR10e's wrists are rated 180 deg/s, its base and shoulder
# 120 deg/s, and the cell slows a move that the base or shoulder leads (or shares) to their rating.
speeds: {joint_rad_s: 3.14, joint_rad_s2: 8.0, linear_mm_s: 750.0, linear_mm_s2: 3000.0}
# recenter_mm: the pin is measured as well anywhere within 20 mm of the image centre (docs/controller.md,
# re-centering), so a close-up is shot again over the pin only where the overview put it more than 10 mm off.
tolerances: {recenter_mm: 10.0, steady_timeout_s: 5.0, line_wait_s: 10.0}
iterations: {recenter_max: 3, grip_retries: 1, reshoots: 1}
policies:
  pin_not_found: reshoot_then_skip
  marker_unreadable: skip
  grip_not_verified: retry_then_hold
  conveyor_not_ready: suspend
  unsuspend: automatic
# A pin leaning too far from its partner for one grip can be pushed upright by a finger first
# (docs/straightening.md): the twin's pins give back 0.25 of a bend on average (docs/simulator.md,
# "Pins pushed"), which is what pushing twenty of them upright would find; the pivot is the stack's
# height (pallet.layer_height_mm).
straightening: {enabled: true, springback: 0.25, pushes_per_wicket: 3, max_tilt_deg: 40.0}
# Where `recipe teach --config` looks for the one wicket laid out to teach its type: the pallet's middle, one
# layer (80 mm) up, where the twin lays it (`sim cell --still`).
teach: {look_at_mm: [565.0, 365.0, 80.0], tilt_deg: 10.0}
daemon:
  state_dir: ../var                 # journal.sqlite and failed-captures/ (wicket-cell run --state-dir overrides)
  http: 127.0.0.1:8470              # /health, /status, /metrics
  stop_timeout_s: 30.0
  retention: {max_age_days: 90, journal_max_mb: 1024, images_max_mb: 2048, prune_every_s: 600, min_free_mb: 500}
  opcua: {enabled: true, endpoint: opc.tcp://127.0.0.1:4840}  # the PackML tags, open on loopback (docs/daemon.md)
