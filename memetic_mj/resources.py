"""Resource estimates before allocation: every command that allocates by a size the user gives
(runs, trials, states, start states, episodes, cores) estimates the memory first and refuses,
with the estimate, what cannot fit, rather than dying in NumPy's allocator half-way."""

from __future__ import annotations

import os

from memetic_mj.config import ConfigError

MUJOCO_RIG_BYTES = 512 * 1024
"""Memory of one MuJoCo rig's ``MjData`` (measured: 0.49 MB resident each for 2,000 of the
truck-and-trailer model), charged per rig a MuJoCo batch holds."""


def available_memory_bytes() -> int:
    """Memory the system can give this process now (MemAvailable), or total physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_fits(need_bytes: float, what: str, advice: str) -> None:
    """Refuse work estimated to need more than 90 % of the memory available now."""
    have = available_memory_bytes()
    if need_bytes > 0.9 * have:
        raise ConfigError(
            f"{what} needs about {need_bytes / 2**30:.1f} GiB of memory, more than the {have / 2**30:.1f} GiB available; {advice}"
        )
