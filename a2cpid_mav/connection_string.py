"""The grammar of the connection strings that :mod:`a2cpid_mav.transport` opens (its docstring lists
them), touching no socket or port: the config checks ``link.connect`` with it when a file is loaded."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["DEFAULT_BAUD", "Endpoint", "connection_string_problem", "parse_connection_string"]

DEFAULT_BAUD = 115200


class Endpoint(NamedTuple):
    """What a connection string names: ``scheme`` udpin, udpout, tcp or serial; ``host`` the host (for
    serial the device); ``port`` the port (for serial the baud rate)."""

    scheme: str
    host: str
    port: int


def parse_connection_string(url: str) -> Endpoint:
    """The endpoint connection string ``url`` names (surrounding blanks ignored); a ValueError saying
    what is wrong with it."""
    text = url.strip()
    if text.startswith("/dev/") or text.upper().startswith("COM"):
        device, _, baud_text = text.partition(",")
        return Endpoint("serial", device, _baud(baud_text))
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise ValueError(
            "unknown connection string; use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT "
            "or /dev/DEVICE,BAUD"
        )
    scheme = scheme.lower()
    if scheme == "serial":
        device, _, baud_text = rest.removeprefix("//").rpartition(":")
        if not device.startswith("/") and not device.upper().startswith("COM"):
            device, baud_text = rest.removeprefix("//"), ""
        return Endpoint("serial", device, _baud(baud_text))
    if scheme not in ("udpin", "udp", "udpout", "tcp"):
        raise ValueError(f"unknown scheme {scheme!r}; use udpin, udp, udpout, tcp or serial")
    host, port = _host_port(rest)
    if scheme in ("udpin", "udp"):
        return Endpoint("udpin", host or "127.0.0.1", port)
    if not host or port == 0:
        raise ValueError(f"{scheme} needs a host and a port 1..65535")
    return Endpoint(scheme, host, port)


def _host_port(rest: str) -> tuple[str, int]:
    if rest.startswith("//"):
        rest = rest[2:]
    if rest.startswith("["):
        host, sep, tail = rest[1:].partition("]")
        if not sep or not tail.startswith(":"):
            raise ValueError("expected [IPV6]:PORT")
        port_text = tail[1:]
    else:
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise ValueError("expected HOST:PORT after the scheme")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"port must be a number 0..65535, got {port_text!r}")
    return host, int(port_text)


def _baud(text: str) -> int:
    if not text:
        return DEFAULT_BAUD
    if not text.isdigit() or int(text) <= 0:
        raise ValueError(f"baud rate must be a positive integer, got {text!r}")
    return int(text)


def connection_string_problem(url: str) -> str | None:
    """What is wrong with connection string ``url``, or None if it is well formed."""
    try:
        parse_connection_string(url)
    except ValueError as err:
        return str(err)
    return None
