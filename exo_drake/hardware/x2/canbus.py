"""Opening the X2's CAN bus with python-can, and the frames both ends share.

``socketcan`` on a robot (``can0``; the bit rate is the interface's, set
with ``ip link set can0 type can bitrate 1000000``); ``udp_multicast``
between processes on one machine (tests, ``sim-x2-can``), always with hop
limit / TTL 0 so that no frame leaves the machine -- checked here by
reading the socket option back; ``virtual`` inside one process.
"""

from __future__ import annotations

import socket
import struct

import can

from exo_drake.hardware.x2.config import CanBus
from exo_drake.config.params import ParamError

IMU_POLL_ID = 0x3F        # Technaid broadcast ID (TechnaidIMU.h)
IMU_REPLY_OFFSET = 16     # replies on network ID + 16 (TechnaidIMU.cpp)
CYCLE_MARKER = struct.Struct("<IH")   # CANopen TIME: ms after midnight, days


def open_can_bus(bus: CanBus) -> can.BusABC:
    """The python-can bus of ``bus`` (module doc); ParamError naming the
    field when it cannot be opened or a multicast TTL is not 0."""
    try:
        if bus.interface == "udp_multicast":
            b = can.Bus(interface="udp_multicast", channel=bus.channel,
                        port=bus.port, hop_limit=bus.hop_limit)
            ttl = multicast_ttl(b)
            if ttl != 0:
                b.shutdown()
                raise ParamError(f"bus.hop_limit: the socket's multicast TTL "
                                 f"is {ttl}, must be 0")
            return b
        if bus.interface == "virtual":
            return can.Bus(interface="virtual", channel=bus.channel)
        return can.Bus(interface="socketcan", channel=bus.channel)
    except (OSError, can.CanError) as e:
        raise ParamError(f"bus: cannot open {bus.interface} channel "
                         f"{bus.channel!r} ({e})") from e


def multicast_ttl(bus: can.BusABC) -> int:
    """The IPv4 multicast TTL (or IPv6 hop limit) of a udp_multicast bus's
    socket, read back from the kernel."""
    sock = bus._multicast._socket   # python-can keeps the one socket here
    if sock.family == socket.AF_INET6:
        raw = sock.getsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_HOPS)
    else:
        raw = sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL)
    return int(raw)


def cycle_marker(k: int, period: float) -> bytes:
    """The simulated robot's end-of-cycle frame (a CANopen TIME object
    carrying the simulation clock t_k in ms): paced mode's "the robot has
    answered". Not part of the simulated X2 network: no fault touches it."""
    ms = int(round(k * period * 1e3))
    return CYCLE_MARKER.pack(ms % 86_400_000, ms // 86_400_000)


def marker_ms(data: bytes) -> int:
    ms, days = CYCLE_MARKER.unpack(bytes(data[:6]))
    return ms + 86_400_000 * days
