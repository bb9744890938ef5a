from __future__ import annotations

import threading

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import TransportError
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.transport import Transport, memory_pair


def test_memory_pair_delivers_datagrams_both_ways_in_order() -> None:
    a, b = memory_pair()
    assert isinstance(a, Transport)
    a.send(b"one")
    a.send(b"two")
    b.send(b"back")
    assert (b.recv(0.0), b.recv(0.0), b.recv(0.0)) == (b"one", b"two", None)
    assert a.recv(0.0) == b"back"
    b.close()
    a.send(b"lost")  # the far end is gone: dropped, like a datagram
    with pytest.raises(TransportError, match="closed"):
        b.send(b"x")


def test_connection_over_memory_pair_with_a_vehicle_thread() -> None:
    ours, theirs = memory_pair()
    vehicle = Codec(1, 1)

    def speak() -> None:
        theirs.send(vehicle.encode(mavlink2.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3)))

    thread = threading.Thread(target=speak)
    thread.start()
    conn = Connection(ours, Codec(255, 191))
    hb = conn.wait_heartbeat(5.0)  # recv blocks on the condition until the thread has sent
    thread.join()
    assert (hb.sysid, hb.autopilot) == (1, 12)
