"""
A ROS domain of this process's own, so that runs on a shared machine never hear each other.

Every test process, demo and benchmark of balance_ros claims its domain here: the first of
1..101 (the ids Fast DDS accepts with localhost discovery), starting from one picked by the pid,
whose lock file (``<tmp>/balance_ros_domains/<id>.lock``, an exclusive ``flock``) no other live
process holds.  The lock is held until this process exits (the kernel drops it even on a crash);
its children inherit the domain through ``ROS_DOMAIN_ID``.  A pid-based pick alone let two
concurrent runs share a domain one time in 101.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
import tempfile
from typing import IO

from balance_ros.core.errors import ConfigError

MAX_DOMAIN_ID = 101
"""With discovery restricted to localhost, Fast DDS accepts domain ids 0..101 on Linux."""
LOCK_DIRECTORY = Path(tempfile.gettempdir()) / 'balance_ros_domains'

_claimed: tuple[int, IO[str]] | None = None


def claim_domain() -> int:
    """
    Return this process's domain (1..MAX_DOMAIN_ID), claimed on the first call.

    ConfigError if every one is held by another live process.
    """
    global _claimed
    if _claimed is None:
        LOCK_DIRECTORY.mkdir(parents=True, exist_ok=True)
        start = os.getpid() % MAX_DOMAIN_ID
        for offset in range(MAX_DOMAIN_ID):
            domain = 1 + (start + offset) % MAX_DOMAIN_ID
            handle = open(LOCK_DIRECTORY / f'{domain}.lock', 'a')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            _claimed = domain, handle
            break
        else:
            raise ConfigError(
                f'every ROS domain 1..{MAX_DOMAIN_ID} is held by another balance_ros process '
                f'(locks in {LOCK_DIRECTORY})')
    return _claimed[0]


def isolate() -> int:
    """
    Claim this process's domain and put it, with localhost-only discovery.

    Into the environment (``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE``) before rclpy
    starts; returns the domain.
    """
    domain = claim_domain()
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return domain
