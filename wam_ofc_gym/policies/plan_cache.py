"""The plan cache shared by :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` and
:class:`~wam_ofc_gym.policies.mpc.MPCPolicy`: episodes with the same start and target reuse their plan.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Hashable, Iterator


class PlanCache:
    """A least-recently-used map from task keys (``policies.ilqg._task_key``) to plans.

    Args:
        size: number of entries kept, >= 1; storing one more drops the least recently used (read or stored).
    """

    def __init__(self, size: int):
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"cache_size must be an integer >= 1, got {size!r}")
        self.size = size
        self._entries: OrderedDict = OrderedDict()

    def get(self, key: Hashable) -> Any | None:
        """The entry of ``key`` (now the most recently used), or ``None``."""
        value = self._entries.get(key)
        if value is not None:
            self._entries.move_to_end(key)
        return value

    def put(self, key: Hashable, value: Any) -> None:
        """Store ``value`` under ``key`` as the most recently used entry, dropping the oldest beyond :attr:`size`."""
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.size:
            self._entries.popitem(last=False)

    def items(self) -> Iterator:
        """(key, entry) pairs, least recently used first."""
        return iter(self._entries.items())

    def __contains__(self, key: Hashable) -> bool:
        return key in self._entries

    def __len__(self) -> int:
        return len(self._entries)
