"""The pin gripper's fingers as the controller's tool IO sees them: a valve on tool output 0, a sensor
per finger on tool inputs 0 and 1 that reports a pin once the fingers have travelled.

One model for both places a gripper is simulated: the UR simulator's stand-in (its `fingers` request,
for driver tests without a world) and the digital twin, which decides from the world which pins the
fingers hold.
"""

from __future__ import annotations

from dataclasses import dataclass

# Simulated seconds from the valve switching to the sensors' new state: the stroke of a small
# pneumatic parallel gripper (some 10 mm at about 0.1 m/s) and its sensors' switching.
FINGER_DELAY_S = 0.1


@dataclass
class Fingers:
    delay_s: float = FINGER_DELAY_S
    closed: bool = False
    changed_at: float = 0.0  # simulated seconds

    def valve(self, closed: bool, now: float) -> bool:
        """The valve's state at `now`; True if it switched then (the fingers start to travel)."""
        if closed == self.closed:
            return False
        self.closed, self.changed_at = closed, now
        return True

    def arrived(self, now: float) -> bool:
        """The fingers have travelled since the valve last switched: the sensors show where they are."""
        return now - self.changed_at >= self.delay_s
