"""The vehicle's MAVLink endpoint as a pure state object: bytes in, bytes out, no sockets.

`receive(link, data)` parses a datagram from output `link` and queues replies; `poll()` queues every
stream due at the vehicle's current sim time; the transport drains `Link.out`. Stream rates are per link
(SET_MESSAGE_INTERVAL changes only the link the command came on), defaults from the SR_*_HZ params.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import messages as M  # noqa: N812
from .autopilot import Mode
from .signing import Signer
from .streams import DATA_STREAMS, STREAM_GROUPS, StreamSchedule, build_message
from .vehicle import Vehicle
from .wire import pack

__all__ = ["CONTROL_MSG_IDS", "STREAM_GROUPS", "Counters", "Endpoint", "Link"]

SYSID = 1
COMPID = 1
# ArduPilot's param2 of ARM_DISARM that forces it: arming skips the pre-arm checks, disarming works in
# the air. Any other value is no force (21196 arms with the checks, as ArduPilot does).
FORCE_ARM_MAGIC = 2989
FORCE_DISARM_MAGIC = 21196
CONTROL_MSG_IDS = (
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
    mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET,
)

_ACCEPTED: int = mavlink.MAV_RESULT_ACCEPTED
_DENIED: int = mavlink.MAV_RESULT_DENIED
_FAILED: int = mavlink.MAV_RESULT_FAILED
_UNSUPPORTED: int = mavlink.MAV_RESULT_UNSUPPORTED


@dataclass
class Counters:
    rx_msgs: int = 0
    rx_bad: int = 0  # CRC failures, malformed frames, parser exceptions
    rx_unknown: int = 0  # well-framed messages of ids this dialect does not know
    rx_other_target: int = 0  # addressed to another system or component only: not acted on here
    tx_routed: int = 0  # messages forwarded to another output (MAVLink routing), counted per output
    rx_control: int = 0
    rx_control_refused: int = 0  # control messages the current mode does not accept
    rx_unsigned: int = 0  # signing on: frames without a signature (none is acted on)
    rx_bad_signature: int = 0  # signing on: signed with another key, or altered
    rx_replayed: int = 0  # signing on: correctly signed, but not newer than the stream's last frame
    rx_setup_signing: int = 0  # SETUP_SIGNING messages, ignored: the key comes only from --signing-key
    tx_msgs: int = 0


def _new_parser() -> mavlink.MAVLink:
    p = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
    p.robust_parsing = True
    return p


def _restart_parser(p: mavlink.MAVLink) -> None:
    """Put ``p`` back in the state of a new parser: no bytes kept, waiting for a start marker."""
    p.buf = bytearray()
    p.buf_index = 0
    p.expected_length = mavlink.HEADER_LEN_V1 + 2
    p.have_prefix_error = False


def _parse_datagram(p: mavlink.MAVLink, data: bytes) -> list[Any]:
    """Every frame of ``data``, as ``p.parse_buffer(data)`` gives them (it raises where that raises),
    without its last call, which only finds the buffer empty once every byte is used."""
    msgs = []
    msg = p.parse_char(data)
    while msg is not None:
        msgs.append(msg)
        if p.buf_len() == 0:
            break
        msg = p.parse_char(b"")
    return msgs


@dataclass
class Link:
    """One output: its own encoder (sequence numbers) and parser, stream intervals and outgoing queue."""

    name: str
    mav: Any = field(default_factory=lambda: mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID))
    parser: Any = field(default_factory=_new_parser)
    overrides: dict[int, int] = field(default_factory=dict)  # msgid -> interval us, -1 = off
    stream_rates: dict[int, int] = field(default_factory=dict)  # REQUEST_DATA_STREAM: msgid -> us, -1 off
    next_due: dict[int, int] = field(default_factory=dict)
    out: list[bytes] = field(default_factory=list)
    param_list_requested: bool = False  # a PARAM_REQUEST_LIST of this datagram, answered once at its end


class Endpoint:
    """The vehicle's MAVLink side. With a ``signer`` everything sent is signed and only frames signed
    with its key and a fresh timestamp are acted on (all others are counted and dropped)."""

    def __init__(
        self,
        vehicle: Vehicle,
        link_names: list[str],
        on_control: Callable[[], None] | None = None,
        signer: Signer | None = None,
    ) -> None:
        self.v = vehicle
        self.ap = vehicle.autopilot
        self.params = vehicle.params
        self.links = [Link(n) for n in link_names]
        self.signer = signer
        if signer is not None:
            for link in self.links:
                signer.attach(link.mav)
                signer.attach(link.parser)
        self.on_control = on_control
        self.count = Counters()
        self.streams = StreamSchedule(self.params)
        self._last_state = (self.ap.armed, self.ap.mode)
        self._routes: dict[tuple[int, int], Link] = {}  # (sysid, compid) -> the output last heard from
        self._params_changed = False  # by a PARAM_SET of this datagram: saved once at its end

    # ------------------------------------------------------------------ output helpers
    def _send(self, link: Link, msg: Any) -> None:
        """Queue a message object (framed here), an already framed `bytes`, or a list of frames."""
        if isinstance(msg, list):
            for frame in msg:
                self._send(link, frame)
            return
        link.out.append(msg if isinstance(msg, bytes) else pack(link.mav, msg))
        self.count.tx_msgs += 1

    def _send_all(self, build: Callable[[Any], Any]) -> None:
        for link in self.links:
            self._send(link, build(link.mav))

    def heartbeat(self) -> None:
        if self.signer is not None:
            self.signer.advance()
        self._send_all(lambda mav: M.heartbeat(mav, self.ap))
        self._last_state = (self.ap.armed, self.ap.mode)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self._send_all(lambda mav: mav.statustext_encode(severity, text.encode()[:50]))

    def _flush_events(self) -> None:
        for severity, text in self.ap.texts:
            self.statustext(text, severity)
        self.ap.texts.clear()
        if (self.ap.armed, self.ap.mode) != self._last_state:
            self.heartbeat()

    # ------------------------------------------------------------------ streams
    def poll(self) -> None:
        """Queue every stream due at the current sim time (and events: STATUSTEXT, state-change heartbeat)."""
        if self.signer is not None:
            self.signer.advance()
        if self.ap.texts or (self.ap.armed, self.ap.mode) != self._last_state:
            self._flush_events()
        for link, msgid in self.streams.due(self.links, self.v.time_us):
            self._send(link, self._build(link.mav, msgid))

    def resend(self) -> None:
        """Send every enabled stream once, without touching the schedule (lockstep idle resend)."""
        if self.signer is not None:
            self.signer.advance()
        for link in self.links:
            for msgid in STREAM_GROUPS:
                if self.streams.interval_us(link, msgid) >= 0:
                    self._send(link, self._build(link.mav, msgid))

    def _build(self, mav: Any, msgid: int) -> Any:
        return build_message(mav, self.v, self.params, msgid)

    # ------------------------------------------------------------------ input
    def receive(self, link_index: int, data: bytes) -> bool:
        """Handle one datagram; True if it held at least one valid (and, with signing, verified) message.

        A datagram holds whole frames, so each one starts the link's parser afresh: a truncated or hostile
        frame can never swallow the start of the next datagram. (The signing state is shared, so a replay
        is recognised across datagrams.) Restarted rather than built anew: a new pymavlink parser (its
        struct formats, its signing state) cost about 2 us of the 20 us a lock-step command took here."""
        link = self.links[link_index]
        parser = link.parser
        _restart_parser(parser)
        signer = self.signer
        if signer is not None:
            signer.advance()
        valid = False
        try:
            msgs = _parse_datagram(parser, data)
        except Exception:  # pymavlink raises assorted errors on hostile bytes; never let them out
            self.count.rx_bad += 1
            msgs = []
        if parser.buf_len() > 0:  # an incomplete frame at the end
            self.count.rx_bad += 1
        for msg in msgs:
            try:
                valid = self._dispatch(link, msg) or valid
            except Exception:  # a well-framed message with nonsense fields must not stop the vehicle
                self.count.rx_bad += 1
        # Once per datagram, however many frames asked: a datagram of 4000 list requests queued 224000
        # PARAM_VALUEs and stalled the vehicle for 2.5 s (ArduPilot restarts its one list too).
        if link.param_list_requested:
            link.param_list_requested = False
            for i in range(len(self.params)):
                self._param_value(link, i)
        if self._params_changed:
            self._params_changed = False
            try:
                self.params.save()
            except OSError as exc:
                self.statustext(f"Param save failed: {exc.strerror}"[:50], mavlink.MAV_SEVERITY_ERROR)
        if signer is not None:
            self.count.rx_bad_signature = signer.bad_signature
            self.count.rx_replayed = signer.replayed
        self._flush_events()
        return valid

    def _dispatch(self, link: Link, msg: Any) -> bool:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if str(msg.reason) == "Invalid signature":
                raw = bytes(msg.data)
                if len(raw) > 2 and not raw[2] & mavlink.MAVLINK_IFLAG_SIGNED:
                    self.count.rx_unsigned += 1
                # signed ones are counted by the signer (bad signature or replayed)
            else:
                self.count.rx_bad += 1
            return False
        if isinstance(msg, mavlink.MAVLink_unknown):
            self.count.rx_unknown += 1
            return False
        self.count.rx_msgs += 1
        self._routes[(msg.get_srcSystem(), msg.get_srcComponent())] = link
        if not self._route(link, msg):
            self.count.rx_other_target += 1
            return True
        if mtype == "SETUP_SIGNING":
            self.count.rx_setup_signing += 1
            return True
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, link, msg)
        return True

    def _route(self, came_from: Link, msg: Any) -> bool:
        """Forward ``msg`` as it arrived (signature included) to the other outputs ArduPilot's MAVLink
        routing would send it to; True if it is for this vehicle too.

        A HEARTBEAT goes to every other output, so that each side sees the others' components. Any
        other message goes to each other output on which its target was heard: every output where
        anyone was heard for a broadcast (no target, or target system 0), every output where a
        component of the target system was heard for target component 0 or for another system, the
        output of the target component otherwise. It is for this vehicle if addressed to it (or to
        broadcast ids), or to its system and forwarded nowhere. So a ground station's command reaches
        the companion computer and its COMMAND_ACK comes back, and the companion's STATUSTEXT reaches
        the ground station.
        """
        if msg.get_type() == "HEARTBEAT":
            for link in self.links:
                if link is not came_from:
                    link.out.append(bytes(msg.get_msgbuf()))
                    self.count.tx_routed += 1
            return True
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        match_system = ts in (0, SYSID)
        for_us = match_system and tc in (0, COMPID)
        if for_us and ts != 0 and tc != 0:
            return True  # addressed to this autopilot only
        sent: list[Link] = [came_from]
        for (sysid, compid), link in self._routes.items():
            if link in sent:
                continue
            if ts == 0 or (ts == sysid and (tc in (0, compid) or not match_system)):
                link.out.append(bytes(msg.get_msgbuf()))
                self.count.tx_routed += 1
                sent.append(link)
        return for_us or (match_system and len(sent) == 1)

    def _on_control(self, accepted: bool) -> None:
        self.count.rx_control += 1
        if not accepted:
            self.count.rx_control_refused += 1
        if self.on_control is not None:
            self.on_control()

    def _set_attitude_target(self, link: Link, m: Any) -> None:
        ok = self.ap.offboard_attitude(
            self.v.time_us,
            int(m.type_mask),
            (float(m.q[0]), float(m.q[1]), float(m.q[2]), float(m.q[3])),
            (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate)),
            float(m.thrust),
        )
        self._on_control(ok)

    def _set_actuator_control_target(self, link: Link, m: Any) -> None:
        ok = m.group_mlx == 0 and self.ap.offboard_actuator(
            self.v.time_us, tuple(float(c) for c in m.controls)
        )
        self._on_control(ok)

    def _rc_channels_override(self, link: Link, m: Any) -> None:
        values = [int(getattr(m, f"chan{i}_raw")) for i in range(1, 19)]
        self.v.rc.override(self.v.time_us, m.get_srcSystem(), values)

    # ------------------------------------------------------------------ params
    def _param_value(self, link: Link | None, index: int) -> None:
        spec = self.params.spec(index)
        value = self.params[spec.name]
        n = len(self.params)

        def build(mav: Any) -> Any:
            return mav.param_value_encode(spec.name.encode(), value, spec.ptype, n, index)

        if link is None:
            self._send_all(build)
        else:
            self._send(link, build(link.mav))

    def _param_request_list(self, link: Link, m: Any) -> None:
        link.param_list_requested = True

    def _param_request_read(self, link: Link, m: Any) -> None:
        idx = int(m.param_index)
        if idx < 0:
            found = self.params.index_of(_name(m.param_id))
            if found is None:
                return
            idx = found
        if idx < len(self.params):
            self._param_value(link, idx)

    def _param_set(self, link: Link, m: Any) -> None:
        name = _name(m.param_id)
        idx = self.params.index_of(name)
        if idx is None:
            return  # ArduPilot stays silent on unknown names
        res = self.params.set(name, float(m.param_value))
        if not res.ok:
            self.statustext(f"Param {res.reason}"[:50], mavlink.MAV_SEVERITY_WARNING)
        else:
            self._params_changed = True
        self._param_value(None, idx)  # echo (new value, or the old one when refused) to every link

    # ------------------------------------------------------------------ commands
    def _ack(self, link: Link, m: Any, command: int, result: int) -> None:
        self._send(
            link, link.mav.command_ack_encode(command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        )

    def _command(self, link: Link, m: Any) -> None:
        cmd = int(m.command)
        raw = [float(m.param1), float(m.param2), float(m.param3), float(m.param4)]
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:  # the altitude is param7 (COMMAND_INT: z)
            if m.get_type() == "COMMAND_INT" and m.frame != mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT:
                self._ack(link, m, cmd, _DENIED)  # as ArduCopter: only a height above home
                return
            raw.append(float(m.param7 if m.get_type() == "COMMAND_LONG" else m.z))
        self._ack(link, m, cmd, self._run_command(link, cmd, raw))

    def _run_command(self, link: Link, cmd: int, raw: list[float]) -> int:
        # Arm/disarm and a mode change act only on the values that name them (a NaN is no 0 there:
        # it would disarm, or select STABILIZE); elsewhere NaN / inf mean "unset" or garbage, read as 0.
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(raw[0], raw[1])
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not (math.isfinite(raw[0]) and math.isfinite(raw[1])):
                return _DENIED
            if not int(raw[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return _DENIED
            return _ACCEPTED if self.ap.set_mode(int(raw[1])) else _FAILED
        p = [v if math.isfinite(v) else 0.0 for v in raw]
        if cmd == mavlink.MAV_CMD_NAV_LAND:  # as ArduCopter: a switch to LAND, wherever it is
            return _ACCEPTED if self.ap.set_mode(Mode.LAND) else _FAILED
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:  # likewise a switch to RTL
            return _ACCEPTED if self.ap.set_mode(Mode.RTL) else _FAILED
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            ok, why = self.ap.takeoff(raw[4], self.v.landed)
            if not ok:
                self.statustext(why, mavlink.MAV_SEVERITY_WARNING)
                return _FAILED
            return _ACCEPTED
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msgid, iv = int(p[0]), p[1]
            if msgid not in STREAM_GROUPS:
                return _DENIED
            link.overrides[msgid] = -1 if iv < 0 else int(iv)
            link.next_due[msgid] = self.v.time_us  # apply from now
            self.streams.reschedule()
            return _ACCEPTED
        if cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            return _UNSUPPORTED
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            msg = self._build(link.mav, int(p[0]))
            if msg is None:
                return _DENIED
            self._send(link, msg)
            return _ACCEPTED
        if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(link, M.autopilot_version(link.mav))
            return _ACCEPTED
        if cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            self._send(link, M.home_position(link.mav, self.v.time_us))
            return _ACCEPTED
        return _UNSUPPORTED

    def _arm_disarm(self, action: float, force: float) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM as ArduPilot: p1 exactly 1 arms, exactly 0 disarms, anything else
        (NaN included) is UNSUPPORTED and does nothing; p2 2989 forces an arm, 21196 a disarm."""
        if action == 1.0:
            ok, why = self.ap.arm(force == FORCE_ARM_MAGIC)
        elif action == 0.0:
            ok, why = self.ap.disarm(force == FORCE_DISARM_MAGIC, self.v.landed)
        else:
            return _UNSUPPORTED
        if not ok:
            self.statustext(why, mavlink.MAV_SEVERITY_CRITICAL)
            return _FAILED
        return _ACCEPTED

    def _request_data_stream(self, link: Link, m: Any) -> None:
        """REQUEST_DATA_STREAM (66), as ArduPilot: set the rate [Hz] of a MAV_DATA_STREAM_* group (ALL: every
        group) on this link; start_stop 0 or rate 0 stops it. It replaces what SET_MESSAGE_INTERVAL had set
        for the group's messages (a later SET_MESSAGE_INTERVAL wins again). No reply; unknown groups and
        start_stop other than 0/1 are ignored."""
        start_stop = int(m.start_stop)
        if start_stop not in (0, 1):
            return
        sid = int(m.req_stream_id)
        if sid == mavlink.MAV_DATA_STREAM_ALL:
            msgids = [mid for group in DATA_STREAMS.values() for mid in group]
        elif sid in DATA_STREAMS:
            msgids = list(DATA_STREAMS[sid])
        else:
            return
        hz = int(m.req_message_rate) if start_stop else 0
        iv = round(1e6 / hz) if hz > 0 else -1
        now = self.v.time_us
        for mid in msgids:
            link.stream_rates[mid] = iv
            link.overrides.pop(mid, None)
            link.next_due[mid] = now
        self.streams.reschedule()

    def _set_mode(self, link: Link, m: Any) -> None:
        if int(m.base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ap.set_mode(int(m.custom_mode))

    def _mission_request_list(self, link: Link, m: Any) -> None:
        mtype = int(getattr(m, "mission_type", 0))
        self._send(link, link.mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(), 0, mtype))

    def _mission_count(self, link: Link, m: Any) -> None:
        """An upload: the SITL flies no missions, so one of items is refused at once (MISSION_ACK
        UNSUPPORTED) rather than left to time out (MAVSDK resent MISSION_COUNT for 2.5 s); one of none
        is an empty mission, accepted as ArduPilot does."""
        empty = int(m.count) == 0
        self._mission_ack(link, m, mavlink.MAV_MISSION_ACCEPTED if empty else mavlink.MAV_MISSION_UNSUPPORTED)

    def _mission_clear_all(self, link: Link, m: Any) -> None:
        """Nothing is stored, so clearing succeeds (MAVSDK clears ArduPilot's mission this way)."""
        self._mission_ack(link, m, mavlink.MAV_MISSION_ACCEPTED)

    def _mission_ack(self, link: Link, m: Any, result: int) -> None:
        mtype = int(getattr(m, "mission_type", 0))
        self._send(link, link.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), result, mtype))

    def _timesync(self, link: Link, m: Any) -> None:
        if int(m.tc1) == 0:
            self._send(link, link.mav.timesync_encode(self.v.time_us * 1000, int(m.ts1)))


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()


_HANDLERS: dict[str, Callable[[Endpoint, Link, Any], None]] = {
    "SET_ATTITUDE_TARGET": Endpoint._set_attitude_target,
    "SET_ACTUATOR_CONTROL_TARGET": Endpoint._set_actuator_control_target,
    "PARAM_REQUEST_LIST": Endpoint._param_request_list,
    "PARAM_REQUEST_READ": Endpoint._param_request_read,
    "PARAM_SET": Endpoint._param_set,
    "COMMAND_LONG": Endpoint._command,
    "COMMAND_INT": Endpoint._command,
    "SET_MODE": Endpoint._set_mode,
    "REQUEST_DATA_STREAM": Endpoint._request_data_stream,
    "RC_CHANNELS_OVERRIDE": Endpoint._rc_channels_override,
    "MISSION_REQUEST_LIST": Endpoint._mission_request_list,
    "MISSION_COUNT": Endpoint._mission_count,
    "MISSION_CLEAR_ALL": Endpoint._mission_clear_all,
    "TIMESYNC": Endpoint._timesync,
}
