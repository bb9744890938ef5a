"""The vehicle's flight mode and arming as the daemon last learned them, and the hand-back latch.

After a hand-back the daemon takes control again only once the vehicle has left the daemon's mode
(``flight.vehicle_mode``) and been put back in it: a pilot who changed the mode, or disarmed in it,
keeps the vehicle until they select the mode again. The latch holds through link losses and vehicle
restarts: only the vehicle's mode opens it.
"""

from __future__ import annotations

__all__ = ["VehicleMode"]


class VehicleMode:
    """Mode and arming from heartbeats (and from acknowledged commands), against ``our_mode``."""

    __slots__ = ("armed", "latched", "left_since_handback", "mode", "our_mode")

    def __init__(self, our_mode: int) -> None:
        self.our_mode = our_mode
        self.mode: int | None = None
        self.armed = False
        self.latched = False  # control was handed back and not taken again since
        self.left_since_handback = False  # while latched: the vehicle has left our mode since

    @property
    def in_our_mode(self) -> bool:
        return self.mode == self.our_mode

    @property
    def armed_in_our_mode(self) -> bool:
        return self.in_our_mode and self.armed

    @property
    def may_take_control(self) -> bool:
        """Armed in our mode, and not latched (or the latch was opened by leaving the mode)."""
        return self.armed_in_our_mode and (not self.latched or self.left_since_handback)

    def observe(self, custom_mode: int, armed: bool) -> None:
        """Take a heartbeat's mode and arming; while latched, a change to another mode than ours opens
        the latch."""
        if self.latched and custom_mode not in (self.mode, self.our_mode):
            self.left_since_handback = True
        self.mode, self.armed = custom_mode, armed

    def forget(self) -> None:
        """The vehicle restarted: its mode and arming are unknown until its next heartbeat."""
        self.mode, self.armed = None, False

    def handed_back(self) -> None:
        """Control was handed back: latched until the vehicle leaves our mode."""
        self.latched = True
        self.left_since_handback = False

    def pilot_took_over(self) -> None:
        """The pilot's heartbeat made the hand-back: if it shows another mode, that is itself the
        vehicle leaving ours (selecting ours again takes control again); a disarm in our mode stays
        latched until the mode is left."""
        self.left_since_handback = not self.in_our_mode

    def took_control(self) -> None:
        """The daemon commands the vehicle again: the latch is released."""
        self.latched = False
        self.left_since_handback = False
