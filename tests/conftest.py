"""Test-wide settings: ROS discovery on loopback, a domain id of our own, offscreen GL."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
os.environ.setdefault("MUJOCO_GL", "egl")


def _reserve_domain_id():
    """A ROS domain id no other process on this machine is using, held for the whole test session."""
    try:
        from domain_coordinator import domain_id
    except ImportError:  # outside the ROS environment: ROS tests are skipped anyway
        return None
    context = domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(context.__enter__())
    return context


_DOMAIN_RESERVATION = _reserve_domain_id()
