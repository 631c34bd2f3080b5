"""wam-ofc-gym: optimal feedback control (ILQG) for the Barrett WAM in MuJoCo, as Gymnasium environments.

Importing the package registers ``WamReach4-v0``, ``WamReach7-v0`` and ``WamReach7Pose-v0``.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: The env ids and their fixed kwargs.
ENV_IDS = {
    "WamReach4-v0": {"dof": 4},
    "WamReach7-v0": {"dof": 7},
    "WamReach7Pose-v0": {"dof": 7, "orientation": True},
}

for _id, _kwargs in ENV_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point="wam_ofc_gym.envs.reach:WamReachEnv", max_episode_steps=800, kwargs=_kwargs)
