"""The twin's two lenses and the distances they are used from, named once.

A lens's focal length follows from the camera file's image distance and the focus (thin lens,
f = i s / (i + s)): the 8 mm camera's i = 8.33 mm focused at 250 mm is an 8.06 mm lens, the 12 mm
camera's i = 12.47 mm focused at 300 mm an 11.97 mm lens. At f/11, with 4.4 um pixels and the
thesis's blur limits (2 px near, 5 px far), `wicket-cell optics dof` puts the sharp range at
184 - 2532 mm for the first (overview shots from 650 mm) and 251 - 584 mm for the second
(close-ups from 300 mm): every layer of a pallet within reach is in focus.
"""

from __future__ import annotations

from simulators.scene.render import Optics

FIRST_DISTANCE_MM = 650.0  # the overview shots above the top layer (cell.yaml capture.first_distance_mm)
SECOND_DISTANCE_MM = 300.0  # the close-ups of one pin (capture.second_distance_mm)
WIDE_OPTICS = Optics(f_number=11.0, focus_distance_mm=250.0)  # config/camera-8mm.yaml
CLOSE_OPTICS = Optics(f_number=11.0, focus_distance_mm=300.0)  # config/camera-12mm.yaml
