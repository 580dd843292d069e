"""A rig's address on the link: ``udp://HOST:PORT``, its host an IPv4 address or a name that resolves to one.

The bridge (``rig_address``), the reference target (``--listen``) and ``rig-check`` read addresses
with these two functions, so the three say the same thing about the same bad address.
"""

from __future__ import annotations

import ipaddress
import socket

__all__ = ['parse_address', 'resolve_address']


def parse_address(text: str, *, any_port: bool = False) -> tuple[str, int]:
    """(host, port) of 'udp://HOST:PORT' or 'HOST:PORT' (port 0 too where ``any_port``); ValueError otherwise."""
    rest = text[len('udp://'):] if text.startswith('udp://') else text
    host, sep, port = rest.rpartition(':')
    if not sep or not host or '/' in host or not port.isdigit() or not (0 if any_port else 1) <= int(port) < 65536:
        msg = f'{text!r} is not a rig address of the form udp://HOST:PORT'
        raise ValueError(msg)
    return host, int(port)


def resolve_address(text: str, *, any_port: bool = False) -> tuple[str, int]:
    """(IPv4 address, port) of a rig address (:func:`parse_address`) whose host is an IPv4 address or
    a name that resolves to one; otherwise a ValueError that names the address and says why. The
    link is IPv4 (the socket is ``AF_INET``): an IPv6 address is refused, not tried."""
    host, port = parse_address(text, any_port=any_port)
    bare = host.removeprefix('[').removesuffix(']')
    if ':' in bare:
        msg = f'{text!r}: {bare} is an IPv6 address; the rig link is IPv4 (udp://A.B.C.D:PORT, or a host name with one)'
        raise ValueError(msg)
    if all(part.isdigit() for part in host.split('.')):  # meant as a dotted quad: never looked up as a name
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            msg = f'{text!r}: {host} is not an IPv4 address (four numbers 0..255, as in 192.168.1.50)'
            raise ValueError(msg) from None
        return host, port
    try:
        found = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        why = exc.strerror if isinstance(exc, socket.gaierror) else 'not a valid host name'
        msg = f'{text!r}: the host name {host} does not resolve to an IPv4 address ({why})'
        raise ValueError(msg) from None
    return str(found[0][4][0]), port
