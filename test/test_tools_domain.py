"""
Concurrent balance_ros processes on one machine claim distinct ROS domains, released at exit.

And load the shipped Fast DDS profile.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
import subprocess
import sys

from balance_ros.nodes.common import DDS_PROFILE, DDS_PROFILE_VARIABLES
from balance_ros.tools.domain import claim_domain, LOCK_DIRECTORY, MAX_DOMAIN_ID
import pytest

CLAIM_AND_WAIT = ('import sys; from balance_ros.tools.domain import claim_domain; '
                  'print(claim_domain(), flush=True); sys.stdin.read()')


def test_concurrent_processes_get_distinct_domains_and_release_them() -> None:
    holders = [subprocess.Popen([sys.executable, '-c', CLAIM_AND_WAIT], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True) for _ in range(4)]
    try:
        domains = [int(holder.stdout.readline()) for holder in holders]
    finally:
        for holder in holders:
            holder.communicate('')
    mine = claim_domain()  # this test process's (conftest claimed it)
    assert len({*domains, mine}) == 5 and all(1 <= d <= MAX_DOMAIN_ID for d in domains)
    # once they exit, their domains are free again; this process's own stays held
    for domain in domains:
        with open(LOCK_DIRECTORY / f'{domain}.lock', 'a') as handle:
            fcntl.flock(handle,
                        fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises BlockingIOError if still held
            fcntl.flock(handle, fcntl.LOCK_UN)
    with open(LOCK_DIRECTORY / f'{mine}.lock', 'a') as handle, pytest.raises(BlockingIOError):
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)


SHOW_PROFILE = (
    'import os; from balance_ros.nodes.common import DDS_PROFILE_VARIABLES, use_dds_profile; '
    'print(use_dds_profile(), *(os.environ.get(name) for name in DDS_PROFILE_VARIABLES))')


def test_processes_load_the_shipped_dds_profile_unless_the_user_names_one(tmp_path: Path) -> None:
    """use_dds_profile points Fast DDS at the shipped, well-formed profile; a user's file wins."""
    import xml.etree.ElementTree as ElementTree

    def show(**user: str) -> list[str]:
        clean = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARIABLES}
        return subprocess.run([sys.executable, '-c', SHOW_PROFILE], env={**clean, **user},
                              capture_output=True, text=True, check=True).stdout.split()

    used, fastdds, fastrtps = show()
    assert used == fastdds and fastrtps == 'None'
    assert Path(used).samefile(Path(__file__).parent.parent / DDS_PROFILE)
    period = ElementTree.parse(used).getroot().find(
        './{*}data_writer/{*}times/{*}heartbeat_period')
    assert (int(period.find('{*}sec').text), int(period.find('{*}nanosec').text)) == (0,
                                                                                      50_000_000)
    mine = str(tmp_path / 'mine.xml')
    assert show(FASTDDS_DEFAULT_PROFILES_FILE=mine) == ['None', mine, 'None']
    assert show(FASTRTPS_DEFAULT_PROFILES_FILE=mine) == ['None', 'None', mine]
