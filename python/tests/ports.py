"""Free UDP port blocks for the tests that start galopp-cfsim (one port per drone)."""
import socket

import pytest


def free_port_block(n, first, last):
    """A base port in [first, last) with n free UDP ports above it, else the test is skipped."""
    for base in range(first, last, 10):
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind(("127.0.0.1", base + i))
                socks.append(s)
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    pytest.skip("no free UDP port block")
