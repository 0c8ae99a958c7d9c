"""Off-policy algorithms beside rsl_rl's PPO: SAC, TD3 and DDPG for thousands of parallel envs. DDPG is
the TD3 module with TD3's three changes off (its `[algo.ddpg]` settings)."""

from __future__ import annotations

from locomotion.algos.common import OffPolicyAlgorithm
from locomotion.algos.sac import SAC
from locomotion.algos.td3 import TD3

ALGORITHMS: dict[str, type[OffPolicyAlgorithm]] = {"sac": SAC, "td3": TD3, "ddpg": TD3}
