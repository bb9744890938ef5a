"""The vehicle's flight mode and arming as the daemon last learned them, and the hand-back latch.

After a hand-back the daemon takes control again only once the vehicle has left the daemon's mode
(``flight.vehicle_mode``) and been put back in it: a pilot who changed the mode, or disarmed in it,
keeps the vehicle until they select the mode again.
"""

from __future__ import annotations

__all__ = ["VehicleMode"]


class VehicleMode:
    """Mode and arming from heartbeats (and from acknowledged commands), against ``our_mode``."""

    __slots__ = ("armed", "left_since_handback", "mode", "our_mode")

    def __init__(self, our_mode: int) -> None:
        self.our_mode = our_mode
        self.mode: int | None = None
        self.armed = False
        self.left_since_handback = False  # the latch: True once the mode was left after a hand-back

    @property
    def in_our_mode(self) -> bool:
        return self.mode == self.our_mode

    @property
    def armed_in_our_mode(self) -> bool:
        return self.in_our_mode and self.armed

    def observe(self, custom_mode: int, armed: bool, *, handed_back: bool) -> None:
        """Take a heartbeat's mode and arming; while ``handed_back``, a change to another mode than
        ours opens the latch."""
        if handed_back and custom_mode not in (self.mode, self.our_mode):
            self.left_since_handback = True
        self.mode, self.armed = custom_mode, armed

    def handed_back(self) -> None:
        """Control was handed back: the latch closes until the vehicle leaves our mode."""
        self.left_since_handback = False

    def pilot_took_over(self) -> None:
        """The pilot's heartbeat made the hand-back: if it shows another mode, that is itself the
        vehicle leaving ours (selecting ours again takes control again); a disarm in our mode stays
        latched until the mode is left."""
        self.left_since_handback = not self.in_our_mode
