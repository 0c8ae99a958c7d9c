"""Task configuration: one declarative TOML file per task, built into frozen, typed dataclasses.

A task file names its robot and sets the commands, observation groups, reward and termination terms,
randomization and the learning algorithm. Every key is checked when the task is loaded; `--set
key=value` overrides any of them before that check. Term parameters (the keys of a term table other
than `weight`, `scale`, `noise` and `clip`) are checked against the term's signature when the env
is built.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from locomotion.errors import UserInputError
from locomotion.paths import data_dir, resolve
from locomotion.typed import REST, build, read_toml, to_dict


@dataclass(frozen=True)
class SimConfig:
    dt: float = 0.005  # s per physics substep
    decimation: int = 4  # substeps per policy step: 50 Hz
    action_delay: tuple[int, int] = (0, 0)  # policy steps, drawn per env at each reset


@dataclass(frozen=True)
class CommandCurriculumConfig:
    """Widen the vx range by `step` whenever episodes track it better than `threshold` of the max."""

    enabled: bool = False
    max_lin_vel_x: tuple[float, float] = (-2.0, 2.0)
    step: float = 0.1
    threshold: float = 0.8


@dataclass(frozen=True)
class CommandConfig:
    """Velocity commands in the base's heading frame: vx, vy (m/s) and yaw rate (rad/s)."""

    resample_s: tuple[float, float] = (10.0, 10.0)  # each env draws its next resample time from here
    lin_vel_x: tuple[float, float] = (-1.0, 1.0)
    lin_vel_y: tuple[float, float] = (-1.0, 1.0)
    ang_vel_z: tuple[float, float] = (-1.0, 1.0)
    heading: bool = False  # sample a heading instead of a yaw rate; yaw rate = k · wrap(heading − yaw)
    heading_stiffness: float = 0.5  # k, 1/s
    standing_fraction: float = 0.1  # share of envs commanded to stand still
    curriculum: CommandCurriculumConfig = CommandCurriculumConfig()


@dataclass(frozen=True)
class ObsTermConfig:
    scale: float = 1.0
    noise: float = 0.0  # uniform ±noise added before scaling, when the group's noise is on
    clip: float = 100.0
    params: dict[str, Any] = field(default_factory=dict, metadata={REST: True})


@dataclass(frozen=True)
class ObsGroupConfig:
    terms: dict[str, ObsTermConfig]
    noise: bool = True
    history: int = 1  # stack this many past frames, newest last


@dataclass(frozen=True)
class RewardTermConfig:
    weight: float
    params: dict[str, Any] = field(default_factory=dict, metadata={REST: True})


@dataclass(frozen=True)
class TerminationTermConfig:
    params: dict[str, Any] = field(default_factory=dict, metadata={REST: True})


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomization at each env's reset, and pushes during episodes."""

    enabled: bool = True
    friction: tuple[float, float] = (0.4, 1.25)  # sliding friction of every geom
    added_base_mass: tuple[float, float] = (-1.0, 2.0)  # kg
    base_com_offset: float = 0.02  # m, uniform ± per axis
    kp_scale: tuple[float, float] = (0.9, 1.1)
    kd_scale: tuple[float, float] = (0.9, 1.1)
    joint_pos_noise: float = 0.1  # rad, uniform ± around the default pose at reset
    base_velocity_noise: float = 0.3  # m/s and rad/s, uniform ± at reset
    pushes: bool = True
    push_interval_s: tuple[float, float] = (5.0, 10.0)
    push_velocity: float = 0.5  # m/s, uniform ± added to the base's x and y velocity


@dataclass(frozen=True)
class TerrainConfig:
    """The ground: a plane, or a heightfield grid of tiles (rows: difficulty levels; columns: types)."""

    kind: Literal["plane", "grid"] = "plane"
    tile_size: float = 8.0  # m, side of a square tile
    num_levels: int = 10  # rows, difficulty 0 (easiest) .. num_levels − 1
    num_cols: int = 18  # columns, shared out among the types by `proportions`
    proportions: dict[str, float] = field(default_factory=lambda: {"flat": 1.0})
    border: float = 2.0  # m of flat ground around the grid
    resolution: float = 0.1  # m between heightfield samples
    seed: int = 0
    curriculum: bool = True  # promote/demote levels by distance walked; else spread uniformly
    max_init_level: int = 3  # with the curriculum, robots start on levels 0..max_init_level


@dataclass(frozen=True)
class EvalConfig:
    """The fixed-seed evaluation of `locomotion eval`."""

    commands: tuple[tuple[float, float, float], ...] = ((0.5, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    envs_per_command: int = 16
    duration_s: float = 10.0
    warmup_s: float = 1.0  # tracking errors count after this settling time
    seed: int = 0
    # --terrain-matrix: every tile type × level, this command, for this long; success means no
    # fall and a progress of at least `success_progress` of the commanded distance.
    terrain_command: tuple[float, float, float] = (0.6, 0.0, 0.0)
    terrain_duration_s: float = 5.0
    terrain_envs_per_cell: int = 4
    success_progress: float = 0.5


@dataclass(frozen=True)
class PPOConfig:
    """rsl_rl PPO and its actor-critic; the names are rsl_rl's."""

    num_steps_per_env: int = 24
    save_interval: int = 50
    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_noise_std: float = 1.0
    obs_normalization: bool = True
    learning_rate: float = 1.0e-3
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.01
    desired_kl: float = 0.01
    max_grad_norm: float = 1.0
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    compile: bool = False  # torch.compile the actor and critic (rsl_rl's option; slow to start)


@dataclass(frozen=True)
class OffPolicyConfig:
    """What SAC and TD3 share (`locomotion/algos/`). Defaults follow FastTD3 / FastSAC (Seo et al.,
    2025): thousands of envs, large batches, several updates per env step, replay on the device."""

    steps_per_iteration: int = 4  # env steps of all envs per iteration, then their gradient updates
    updates_per_step: int = 2  # gradient updates per env step (of all envs)
    batch_size: int = 32768  # transitions per gradient update
    buffer_steps: int = 4096  # steps kept per env: capacity = buffer_steps × num_envs transitions
    learning_starts: int = 10  # env steps collected before the first update; must exceed n_step
    n_step: int = 1  # n of the n-step return; a window stops at its first done
    gamma: float = 0.99  # discount per env step
    tau: float = 0.1  # Polyak rate of the target networks: θ' ← τ θ + (1 − τ) θ'
    actor_learning_rate: float = 3.0e-4
    critic_learning_rate: float = 3.0e-4
    weight_decay: float = 0.1  # AdamW's, for the actor and the critics
    max_grad_norm: float = 0.0  # clip each network's gradient norm to this; 0: no clipping
    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    critic_hidden_dims: tuple[int, ...] = (1024, 512, 256)  # each of the two Q networks
    activation: Literal["relu", "elu", "silu", "tanh"] = "relu"
    action_bound: float = 1.0  # actions are tanh-bounded in ±action_bound; q* = q0 + action_scale · a
    obs_normalization: bool = True  # running mean/variance of the actor's and the critics' inputs
    bf16: bool = False  # bfloat16 autocast of the losses' forward passes
    compile: bool = False  # torch.compile the losses (slow to start; for long GPU runs)
    save_interval: int = 100  # iterations between checkpoints


@dataclass(frozen=True)
class TD3Config(OffPolicyConfig):
    """TD3 (Fujimoto et al., 2018) with FastTD3's per-env exploration noise."""

    policy_delay: int = 2  # d: the actor and the targets update every d critic updates
    exploration_std: tuple[float, float] = (0.2, 0.8)  # per-env σ, drawn at each reset; × action_bound
    smoothing_std: float = 0.2  # σ of the target-policy smoothing noise ε; × action_bound
    smoothing_clip: float = 0.5  # c: ε is clipped to ±c; × action_bound


@dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    """SAC (Haarnoja et al., 2018) with a tanh-squashed Gaussian and an automatic temperature
    (target entropy −|A|)."""

    temperature_learning_rate: float = 3.0e-4
    init_temperature: float = 0.001  # α at the start
    log_std_range: tuple[float, float] = (-5.0, 2.0)  # the pre-tanh Gaussian's log σ is squashed into this


@dataclass(frozen=True)
class AlgoConfig:
    ppo: PPOConfig = PPOConfig()
    sac: SACConfig = SACConfig()
    td3: TD3Config = TD3Config()


@dataclass(frozen=True)
class TaskConfig:
    name: str
    robot: str  # a bundled robot's name, or a descriptor path relative to the task file
    observations: dict[str, ObsGroupConfig]
    rewards: dict[str, RewardTermConfig]
    terminations: dict[str, TerminationTermConfig]
    description: str = ""
    episode_length_s: float = 20.0
    # Clip each step's total reward at zero (legged_gym's trick): early, flailing policies would
    # otherwise learn that ending the episode is cheaper than paying the penalties.
    only_positive_rewards: bool = False
    sim: SimConfig = SimConfig()
    commands: CommandConfig = CommandConfig()
    randomization: RandomizationConfig = RandomizationConfig()
    terrain: TerrainConfig = TerrainConfig()
    eval: EvalConfig = EvalConfig()
    algo: AlgoConfig = AlgoConfig()

    @property
    def policy_dt(self) -> float:
        return self.sim.dt * self.sim.decimation

    @property
    def max_episode_steps(self) -> int:
        return math.ceil(self.episode_length_s / self.policy_dt)


def bundled_tasks() -> dict[str, Path]:
    """Name -> path of every task file shipped in `tasks/`."""
    return {p.stem: p for p in sorted(data_dir("tasks").glob("*.toml"))}


def load_task(name_or_path: str | Path, overrides: tuple[str, ...] = ()) -> TaskConfig:
    """Load a bundled task by name (`go1-flat`) or a task file by path, applying `key=value` overrides."""
    path = resolve("task", name_or_path, bundled_tasks())
    raw = read_toml(path)
    robot = raw.get("robot")
    if isinstance(robot, str) and robot.endswith(".toml"):
        raw["robot"] = str((path.parent / robot).resolve())
    return config_from_dict(raw, overrides)


def config_from_dict(raw: dict[str, Any], overrides: tuple[str, ...] = ()) -> TaskConfig:
    raw = copy.deepcopy(raw)
    for item in overrides:
        apply_override(raw, item)
    return build(TaskConfig, raw, where="")


def apply_override(raw: dict[str, Any], item: str) -> None:
    """Set `a.b.c=value` in the raw task dict. The value is read as TOML (`0.5`, `true`, `[1, 2]`),
    else taken as a bare string. Unknown keys and wrong types are caught when the config is built."""
    key, sep, text = item.partition("=")
    if not sep or not key:
        raise UserInputError(f"--set expects key=value, got {item!r}")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    *parents, leaf = key.split(".")
    node = raw
    for i, part in enumerate(parents):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise UserInputError(f"--set {item!r}: {'.'.join(parents[: i + 1])!r} is not a table")
        node = child
    node[leaf] = value


def for_play(config: TaskConfig) -> TaskConfig:
    """The same task with randomization, pushes and observation noise off: for play, eval and viewing."""
    return dataclasses.replace(
        config,
        randomization=dataclasses.replace(config.randomization, enabled=False, pushes=False),
        observations={
            name: dataclasses.replace(group, noise=False) for name, group in config.observations.items()
        },
    )


def save_config(config: TaskConfig, path: Path) -> None:
    """Write the resolved config as JSON (loadable with `config_from_dict`)."""
    path.write_text(json.dumps(to_dict(config), indent=2) + "\n")


def read_config(path: Path) -> TaskConfig:
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserInputError(f"No resolved config at {path}: is this a run directory?") from None
    except json.JSONDecodeError as e:
        raise UserInputError(f"Corrupt config {path}: {e}") from None
    return config_from_dict(raw)
