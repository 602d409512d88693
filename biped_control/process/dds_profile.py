"""The package's Fast DDS profile (`config/fastdds.xml`), used unless the user chose one."""

from __future__ import annotations

import os

from biped_control.config import default_config_path


def use_package_dds_profile() -> None:
    """
    Point Fast DDS at the package's `config/fastdds.xml` unless the user chose a profile.

    It shortens the participant announcement and heartbeat periods so that late-matching
    readers and lost samples are repaired within milliseconds (see the file). Must run before
    the first participant of the process is created.
    """
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        if os.environ.get(name):
            return
    profile = default_config_path().parent / 'fastdds.xml'
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
