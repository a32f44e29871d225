"""The study's tasks as gymnasium goal environments, registered under the ``lierl/`` namespace."""

from lierl_worker.envs.direct import DirectOrientationEnv, DirectOrientationVecEnv

__all__ = ["DirectOrientationEnv", "DirectOrientationVecEnv", "register"]


def register() -> None:
    import gymnasium as gym

    if "lierl/DirectOrientation-v0" not in gym.registry:
        gym.register(id="lierl/DirectOrientation-v0", entry_point="lierl_worker.envs.direct:DirectOrientationEnv")
    if "lierl/ArmOrientation-v0" not in gym.registry:
        gym.register(id="lierl/ArmOrientation-v0", entry_point="lierl_worker.envs.arm:ArmOrientationEnv")
    if "lierl/PickPlaceOrientation-v0" not in gym.registry:
        gym.register(id="lierl/PickPlaceOrientation-v0", entry_point="lierl_worker.envs.pickplace:PickPlaceEnv")
