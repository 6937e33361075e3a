"""The DDS environment of one fleet run: its own domain, log directory, loopback-only transport.

Every process a run starts gets ``ROS_DOMAIN_ID``, ``ROS_LOG_DIR`` and a generated Fast DDS
profile that uses only UDPv4 on 127.0.0.1: no shared-memory transport (so a killed process
leaves nothing in ``/dev/shm``), no socket on the network interface, and initial peers on
127.0.0.1 probed for ``max_participants`` participants (rmw's LOCALHOST mode stops at 32).
With the profile, ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is ``SYSTEM_DEFAULT``: measured here, the
``LOCALHOST`` setting makes rmw_fastrtps replace the profile's transports with its own
(shared memory plus UDP, one socket on the network interface). Without a profile it is
``LOCALHOST``. Plain Python.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Optional

PROFILE_NAME = "mats_ros_udp_localhost"


def fastdds_profile_xml(max_participants: int = 64) -> str:
    """A Fast DDS XML profile: UDPv4 on 127.0.0.1 only, unicast discovery through 127.0.0.1."""
    if not 1 <= max_participants <= 120:
        raise ValueError(f"max_participants must be in [1, 120], got {max_participants}")
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <maxInitialPeersRange>{max_participants}</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="{PROFILE_NAME}" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports><transport_id>udp_loopback</transport_id></userTransports>
        <builtin>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def write_profile(directory: Path, max_participants: int = 64) -> Path:
    path = Path(directory) / "fastdds_udp_localhost.xml"
    path.write_text(fastdds_profile_xml(max_participants))
    return path


def domain_id_for(base: int, offset: int = 0) -> int:
    """A ROS domain id in 1..232 derived from ``base + offset`` (e.g. a process id)."""
    return 1 + (int(base) + int(offset)) % 232


def run_env(domain_id: int, log_dir: Path, profile: Optional[Path],
            base: Optional[Mapping[str, str]] = None) -> dict[str, str]:
    """The environment for every process of a run (``base`` defaults to ``os.environ``)."""
    if not 1 <= int(domain_id) <= 232:
        raise ValueError(f"domain_id must be in 1..232, got {domain_id}")
    env = dict(os.environ if base is None else base)
    env.update({
        "ROS_DOMAIN_ID": str(int(domain_id)),
        "ROS_LOG_DIR": str(log_dir),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST" if profile is None else "SYSTEM_DEFAULT",
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "PYTHONUNBUFFERED": "1",
    })
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")  # several planner processes share the cores: no BLAS thread pools
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    if profile is not None:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    return env
