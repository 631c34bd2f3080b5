"""The per-arm access of :class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv` that Gymnasium's ``SyncVectorEnv``
offers (issue 10, part 3): ``np_random_seed`` / ``np_random`` (tuples over the arms), ``call``, ``get_attr``, and
a ``set_attr`` that refuses (the batched step caches each arm's episode, so changing an arm behind its back
would go unnoticed until its next reset)."""

from __future__ import annotations

from typing import Any


class ArmsAccess:
    """Mixin over ``self.envs`` (the arms, raw :class:`~wam_ofc_gym.envs.reach.WamReachEnv` instances)."""

    @property
    def np_random_seed(self) -> tuple:
        """(num_envs,) tuple of the arms' seeds (``-1`` for an arm seeded without a known seed), as SyncVectorEnv."""
        return self.get_attr("np_random_seed")

    @property
    def np_random(self) -> tuple:
        """(num_envs,) tuple of the arms' ``numpy.random.Generator``, as SyncVectorEnv."""
        return self.get_attr("np_random")

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple:
        """Call the method ``name`` of every arm with ``args`` / ``kwargs`` (or read it when it is not
        callable); a tuple of the num_envs results, as ``SyncVectorEnv.call``."""
        self._check_open()
        out = []
        for env in self.envs:
            value = env.get_wrapper_attr(name)
            out.append(value(*args, **kwargs) if callable(value) else value)
        return tuple(out)

    def get_attr(self, name: str) -> tuple:
        """The attribute ``name`` of every arm (a tuple of num_envs values)."""
        return self.call(name)

    def set_attr(self, name: str, values) -> None:
        """Not supported: raises ``NotImplementedError`` (pass env kwargs to ``gym.make_vec``, or per-arm reset
        options, instead)."""
        raise NotImplementedError(
            f"set_attr({name!r}) is not supported by the batched vector env (it caches each arm's episode); pass "
            "env kwargs to gym.make_vec or per-arm options to reset(options=[...]) instead")

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError("the vector env is closed")
