"""Task configuration: one declarative TOML file per task, built into frozen, typed dataclasses.

A task file names its robot and sets the commands, observation groups, reward and termination terms,
randomization and the learning algorithm. Every key is checked when the task is loaded; `--set
key=value` overrides any of them before that check. Term parameters (the keys of a term table other
than `weight`, `scale`, `noise` and `clip`) are checked against the term's signature when the env
is built. Every numeric field declares its valid range beside its type (`locomotion/ranges.py`).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from locomotion.checked_dataclasses import REST, build, read_toml, to_dict
from locomotion.errors import UserInputError, did_you_mean
from locomotion.files import write_text_atomic
from locomotion.paths import data_dir, resolve
from locomotion.ranges import (
    AT_LEAST_ONE,
    DISCOUNT,
    FINITE,
    FRACTION,
    NON_NEGATIVE,
    ORDERED,
    POSITIVE,
    Range,
)


@dataclass(frozen=True)
class SimConfig:
    dt: Annotated[float, POSITIVE] = 0.005  # s per physics substep
    decimation: Annotated[int, AT_LEAST_ONE] = 4  # substeps per policy step: 50 Hz
    # policy steps, drawn per env at each reset
    action_delay: Annotated[tuple[int, int], Range(ge=0, ordered="<=")] = (0, 0)
    # fuse the env step's torch work into fewer kernels with torch.compile, at the first two steps (it
    # breaks at the simulator's Warp launches and at draws from the env's generator); off by default,
    # as its start-up costs more than it saves in a short run (docs/BENCHMARKS.md, machines H and I)
    compile: bool = False


@dataclass(frozen=True)
class SafetyConfig:
    """The safety filter on PD targets (`locomotion/sim/safety.py`), in training, eval and the export:
    position and velocity limits by discrete-time control-barrier functions, h(x_{k+1}) ≥ (1 − α) h(x_k),
    and the PD torque inside the effort limit. Off by default."""

    enabled: bool = False
    position_alpha: Annotated[float, DISCOUNT] = 0.2  # α of the position limits: 1 lets q* reach them
    velocity_alpha: Annotated[float, DISCOUNT] = 0.5  # α of the velocity limits
    # t_b, s: the position barrier keeps t_b · (speed toward a limit) of braking distance (3 policy steps)
    braking_time: Annotated[float, NON_NEGATIVE] = 0.06
    # a joint whose PD settles within a policy step (g1's ankles) coasts only toward the limit it
    # moves to; false: every joint toward both, as before (schema 2's filter)
    one_way_coast: bool = True


@dataclass(frozen=True)
class CommandCurriculumConfig:
    """Widen the vx range by `step` whenever episodes earn more than `threshold` of `reward`'s maximum
    (the term's weight, per second)."""

    enabled: bool = False
    max_lin_vel_x: Annotated[tuple[float, float], ORDERED] = (-2.0, 2.0)
    step: Annotated[float, POSITIVE] = 0.1
    threshold: Annotated[float, FRACTION] = 0.8
    reward: str = "track_lin_vel_xy"  # the reward term that judges tracking: one of the task's rewards


@dataclass(frozen=True)
class CommandConfig:
    """Velocity commands in the base's heading frame: vx, vy (m/s) and yaw rate (rad/s)."""

    # each env draws its next resample time from here
    resample_s: Annotated[tuple[float, float], Range(gt=0, ordered="<=")] = (10.0, 10.0)
    lin_vel_x: Annotated[tuple[float, float], ORDERED] = (-1.0, 1.0)
    lin_vel_y: Annotated[tuple[float, float], ORDERED] = (-1.0, 1.0)
    ang_vel_z: Annotated[tuple[float, float], ORDERED] = (-1.0, 1.0)
    heading: bool = False  # sample a heading instead of a yaw rate; yaw rate = k · wrap(heading − yaw)
    heading_stiffness: Annotated[float, POSITIVE] = 0.5  # k, 1/s
    standing_fraction: Annotated[float, FRACTION] = 0.1  # share of envs commanded to stand still
    curriculum: CommandCurriculumConfig = CommandCurriculumConfig()


@dataclass(frozen=True)
class ObsTermConfig:
    scale: Annotated[float, FINITE] = 1.0
    # uniform ±noise added before scaling, when the group's noise is on
    noise: Annotated[float, NON_NEGATIVE] = 0.0
    clip: Annotated[float, POSITIVE] = 100.0
    params: dict[str, Any] = field(default_factory=dict, metadata={REST: True})


@dataclass(frozen=True)
class ObsGroupConfig:
    terms: dict[str, ObsTermConfig]
    noise: bool = True
    history: Annotated[int, AT_LEAST_ONE] = 1  # stack this many past frames, newest last


@dataclass(frozen=True)
class RewardTermConfig:
    weight: Annotated[float, FINITE]
    params: dict[str, Any] = field(default_factory=dict, metadata={REST: True})


@dataclass(frozen=True)
class TerminationTermConfig:
    params: dict[str, Any] = field(default_factory=dict, metadata={REST: True})


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomization at each env's reset, and pushes during episodes."""

    enabled: bool = True
    # sliding friction of every geom
    friction: Annotated[tuple[float, float], Range(ge=0, ordered="<=")] = (0.4, 1.25)
    added_base_mass: Annotated[tuple[float, float], ORDERED] = (-1.0, 2.0)  # kg
    base_com_offset: Annotated[float, NON_NEGATIVE] = 0.02  # m, uniform ± per axis
    kp_scale: Annotated[tuple[float, float], Range(gt=0, ordered="<=")] = (0.9, 1.1)
    kd_scale: Annotated[tuple[float, float], Range(ge=0, ordered="<=")] = (0.9, 1.1)
    joint_pos_noise: Annotated[float, NON_NEGATIVE] = 0.1  # rad, uniform ± around the default pose at reset
    base_velocity_noise: Annotated[float, NON_NEGATIVE] = 0.3  # m/s and rad/s, uniform ± at reset
    pushes: bool = True
    push_interval_s: Annotated[tuple[float, float], Range(gt=0, ordered="<=")] = (5.0, 10.0)
    push_velocity: Annotated[float, NON_NEGATIVE] = 0.5  # m/s, uniform ± added to the base's x and y velocity


@dataclass(frozen=True)
class TerrainConfig:
    """The ground: a plane, or a heightfield grid of tiles (rows: difficulty levels; columns: types)."""

    kind: Literal["plane", "grid"] = "plane"
    tile_size: Annotated[float, POSITIVE] = 8.0  # m, side of a square tile
    num_levels: Annotated[int, AT_LEAST_ONE] = 10  # rows, difficulty 0 (easiest) .. num_levels − 1
    num_cols: Annotated[int, AT_LEAST_ONE] = 18  # columns, shared out among the types by `proportions`
    proportions: Annotated[dict[str, float], NON_NEGATIVE] = field(default_factory=lambda: {"flat": 1.0})
    border: Annotated[float, NON_NEGATIVE] = 2.0  # m of flat ground around the grid
    resolution: Annotated[float, Range(gt=0, le="tile_size")] = 0.05  # m between heightfield samples
    seed: Annotated[int, NON_NEGATIVE] = 0
    curriculum: bool = True  # promote/demote levels by distance walked; else spread uniformly
    # with the curriculum, robots start on levels 0..max_init_level
    max_init_level: Annotated[int, NON_NEGATIVE] = 3
    # the share of robots that solve the top level sent to a random level; the others stay on top
    top_level_restart: Annotated[float, FRACTION] = 1.0
    # per tile type, [easiest, hardest] of its parameters, in place of the type's level table
    # (`locomotion/terrain/tiles.py`), e.g. { stairs_up = { step_height = [0.0, 0.1] } }
    level_ranges: Annotated[dict[str, dict[str, tuple[float, float]]], FINITE] = field(default_factory=dict)


@dataclass(frozen=True)
class EvalConfig:
    """The fixed-seed evaluation of `locomotion eval`."""

    commands: Annotated[tuple[tuple[float, float, float], ...], FINITE] = (
        (0.5, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
    )
    envs_per_command: Annotated[int, AT_LEAST_ONE] = 16
    duration_s: Annotated[float, POSITIVE] = 10.0
    # tracking errors count after this settling time
    warmup_s: Annotated[float, Range(ge=0, lt="duration_s")] = 1.0
    seed: Annotated[int, NON_NEGATIVE] = 0
    # --terrain-matrix: every tile type × level, this command, for this long; success means no
    # fall and a progress of at least `success_progress` of the commanded distance.
    terrain_command: Annotated[tuple[float, float, float], FINITE] = (0.6, 0.0, 0.0)
    terrain_duration_s: Annotated[float, POSITIVE] = 5.0
    terrain_envs_per_cell: Annotated[int, AT_LEAST_ONE] = 4
    success_progress: Annotated[float, FRACTION] = 0.5


# rsl_rl's activations (`rsl_rl.utils.resolve_nn_activation`)
Activation = Literal[
    "elu",
    "selu",
    "relu",
    "crelu",
    "lrelu",
    "tanh",
    "sigmoid",
    "softplus",
    "gelu",
    "swish",
    "mish",
    "identity",
]


@dataclass(frozen=True)
class PPOConfig:
    """rsl_rl PPO and its actor-critic; the names are rsl_rl's."""

    num_steps_per_env: Annotated[int, AT_LEAST_ONE] = 24
    save_interval: Annotated[int, AT_LEAST_ONE] = 50
    actor_hidden_dims: Annotated[tuple[int, ...], AT_LEAST_ONE] = (512, 256, 128)
    critic_hidden_dims: Annotated[tuple[int, ...], AT_LEAST_ONE] = (512, 256, 128)
    activation: Activation = "elu"
    init_noise_std: Annotated[float, POSITIVE] = 1.0
    obs_normalization: bool = True
    learning_rate: Annotated[float, POSITIVE] = 1.0e-3
    num_learning_epochs: Annotated[int, AT_LEAST_ONE] = 5
    num_mini_batches: Annotated[int, AT_LEAST_ONE] = 4
    clip_param: Annotated[float, POSITIVE] = 0.2
    gamma: Annotated[float, DISCOUNT] = 0.99
    lam: Annotated[float, FRACTION] = 0.95
    value_loss_coef: Annotated[float, NON_NEGATIVE] = 1.0
    entropy_coef: Annotated[float, NON_NEGATIVE] = 0.01
    desired_kl: Annotated[float, POSITIVE] = 0.01
    max_grad_norm: Annotated[float, POSITIVE] = 1.0
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    compile: bool = False  # torch.compile the actor and critic (rsl_rl's option; slow to start)
    # on CUDA, replay the update's mini-batch steps from a CUDA graph (with the rollout's; --eager: neither)
    update_graph: bool = True


@dataclass(frozen=True)
class OffPolicyConfig:
    """What SAC, TD3 and DDPG share (`locomotion/algos/`). Defaults follow FastTD3 / FastSAC (Seo et al.,
    2025): thousands of envs, large batches, several updates per env step, replay on the device."""

    # env steps of all envs per iteration, then their gradient updates
    steps_per_iteration: Annotated[int, AT_LEAST_ONE] = 4
    updates_per_step: Annotated[int, NON_NEGATIVE] = 2  # gradient updates per env step (of all envs)
    batch_size: Annotated[int, AT_LEAST_ONE] = 32768  # transitions per gradient update
    # steps kept per env: capacity = buffer_steps × num_envs transitions
    buffer_steps: Annotated[int, AT_LEAST_ONE] = 4096
    # env steps collected before the first update; must exceed n_step
    learning_starts: Annotated[int, Range(gt="n_step", le="buffer_steps")] = 10
    n_step: Annotated[int, AT_LEAST_ONE] = 1  # n of the n-step return; a window stops at its first done
    gamma: Annotated[float, DISCOUNT] = 0.99  # discount per env step
    tau: Annotated[float, DISCOUNT] = 0.1  # Polyak rate of the target networks: θ' ← τ θ + (1 − τ) θ'
    actor_learning_rate: Annotated[float, POSITIVE] = 3.0e-4
    critic_learning_rate: Annotated[float, POSITIVE] = 3.0e-4
    weight_decay: Annotated[float, NON_NEGATIVE] = 0.1  # AdamW's, for the actor and the critics
    # clip each network's gradient norm to this; 0: no clipping
    max_grad_norm: Annotated[float, NON_NEGATIVE] = 0.0
    actor_hidden_dims: Annotated[tuple[int, ...], AT_LEAST_ONE] = (512, 256, 128)
    # each of the two Q networks
    critic_hidden_dims: Annotated[tuple[int, ...], AT_LEAST_ONE] = (1024, 512, 256)
    activation: Literal["relu", "elu", "silu", "tanh"] = "relu"
    # actions are tanh-bounded in ±action_bound; q* = q0 + action_scale · a
    action_bound: Annotated[float, POSITIVE] = 1.0
    obs_normalization: bool = True  # running mean/variance of the actor's and the critics' inputs
    bf16: bool = False  # bfloat16 autocast of the losses' forward passes
    compile: bool = False  # torch.compile the losses (slow to start; for long GPU runs)
    # on CUDA, replay each gradient update from CUDA graphs, as the collection's steps are (--eager:
    # neither); off by default until it has run on a GPU
    update_graph: bool = False
    save_interval: Annotated[int, AT_LEAST_ONE] = 100  # iterations between checkpoints


@dataclass(frozen=True)
class TD3Config(OffPolicyConfig):
    """TD3 (Fujimoto et al., 2018) with FastTD3's per-env exploration noise. TD3's three changes to
    DDPG are settings: with all three off this is DDPG (`[algo.ddpg]`, `--algo ddpg`)."""

    twin_critics: bool = True  # clipped double-Q: y takes the min of two target critics; false: one
    target_policy_smoothing: bool = True  # ã' = π'(s') + clipped noise; false: ã' = π'(s')
    # d: the actor and the targets update every d critic updates; 1: no delay
    policy_delay: Annotated[int, AT_LEAST_ONE] = 2
    # per-env σ, drawn at each reset; × action_bound
    exploration_std: Annotated[tuple[float, float], Range(ge=0, ordered="<=")] = (0.2, 0.8)
    # σ of the target-policy smoothing noise ε; × action_bound
    smoothing_std: Annotated[float, NON_NEGATIVE] = 0.2
    smoothing_clip: Annotated[float, NON_NEGATIVE] = 0.5  # c: ε is clipped to ±c; × action_bound
    # a C51 critic (Bellemare et al., 2017), as FastTD3's: each Q is a distribution over `num_atoms`
    # returns spaced evenly on `value_range`, trained by cross-entropy toward its projected target
    distributional: bool = False
    num_atoms: Annotated[int, Range(ge=2)] = 101
    # [v_min, v_max]: returns outside are clipped to it; go1-flat's best return per step, about 0.07,
    # is worth about 7 at γ = 0.99
    value_range: Annotated[tuple[float, float], Range(ordered="<")] = (-10.0, 10.0)


@dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    """SAC (Haarnoja et al., 2018) with a tanh-squashed Gaussian and an automatic temperature
    (target entropy −|A|)."""

    temperature_learning_rate: Annotated[float, POSITIVE] = 3.0e-4
    init_temperature: Annotated[float, POSITIVE] = 0.001  # α at the start
    # the pre-tanh Gaussian's log σ is squashed into this
    log_std_range: Annotated[tuple[float, float], Range(ordered="<")] = (-5.0, 2.0)


@dataclass(frozen=True)
class AlgoConfig:
    """Each algorithm's settings. A table's defaults are its field's default: `ddpg` is TD3 with its
    three changes off (Lillicrap et al., 2016, as the TD3 paper runs it), and keys set under
    `[algo.ddpg]` change that preset, not TD3's defaults."""

    ppo: PPOConfig = PPOConfig()
    sac: SACConfig = SACConfig()
    td3: TD3Config = TD3Config()
    ddpg: TD3Config = TD3Config(twin_critics=False, target_policy_smoothing=False, policy_delay=1)


@dataclass(frozen=True)
class TaskConfig:
    name: str
    robot: str  # a bundled robot's name, or a descriptor path relative to the task file
    observations: dict[str, ObsGroupConfig]
    rewards: dict[str, RewardTermConfig]
    terminations: dict[str, TerminationTermConfig]
    description: str = ""
    episode_length_s: Annotated[float, POSITIVE] = 20.0
    # Clip each step's total reward at zero (legged_gym's trick): early, flailing policies would
    # otherwise learn that ending the episode is cheaper than paying the penalties.
    only_positive_rewards: bool = False
    sim: SimConfig = SimConfig()
    safety: SafetyConfig = SafetyConfig()
    commands: CommandConfig = CommandConfig()
    randomization: RandomizationConfig = RandomizationConfig()
    terrain: TerrainConfig = TerrainConfig()
    eval: EvalConfig = EvalConfig()
    algo: AlgoConfig = AlgoConfig()

    def __post_init__(self) -> None:
        """The relations between tables, checked however the task is built (a file, --set, `replace`)."""
        reward = self.commands.curriculum.reward
        if self.commands.curriculum.enabled and reward not in self.rewards:
            raise UserInputError(
                f"commands.curriculum.reward: {reward!r} is not a reward term of this task."
                f"{did_you_mean(reward, self.rewards)} Its reward terms are: {sorted(self.rewards)}"
            )
        if self.commands.curriculum.enabled and self.rewards[reward].weight <= 0:  # its maximum is the weight
            raise UserInputError(
                f"commands.curriculum.reward: {reward!r} has weight {self.rewards[reward].weight}; the "
                "curriculum judges tracking by a reward term of positive weight"
            )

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
    key, text = key.strip(), text.strip()  # `--set "a.b = 1"` is `a.b=1`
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


def eval_num_envs(task: TaskConfig, requested: int | None) -> int:
    """The env count of `eval`: `requested`, at least one env per eval command, or by default
    `envs_per_command` of each."""
    commands = len(task.eval.commands)
    if requested is not None and requested < commands:
        raise UserInputError(
            f"--num-envs {requested} is fewer than the {commands} eval commands of {task.name!r}"
        )
    return requested or commands * task.eval.envs_per_command


def check_terrain_grid(task: TaskConfig) -> None:
    """`eval --terrain-matrix` walks every cell of a terrain grid: the task must have one."""
    if task.terrain.kind != "grid":
        raise UserInputError(f"Task {task.name!r} has no terrain grid (terrain.kind = {task.terrain.kind!r})")


def save_config(config: TaskConfig, path: Path) -> None:
    """Write the resolved config as JSON (loadable with `config_from_dict`)."""
    write_text_atomic(path, json.dumps(to_dict(config), indent=2) + "\n")


def read_config(path: Path, overrides: tuple[str, ...] = ()) -> TaskConfig:
    """A run directory's resolved config (`config.json`), with `key=value` overrides."""
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserInputError(f"No resolved config at {path}: is this a run directory?") from None
    except json.JSONDecodeError as e:
        raise UserInputError(f"Corrupt config {path}: {e}") from None
    if isinstance(raw, dict) and isinstance(raw.get("safety"), dict):
        # deploy stays standalone (numpy, mujoco, onnxruntime), so the config reads its constant, and
        # lazily: MuJoCo loads only where a run is read, not for `--help` or `list`
        from locomotion.deploy import SCHEMA_2_SAFETY

        # `save_config` writes every field: without braking_time and one_way_coast, the run trained
        # before they existed; one with braking_time only, before the one-way coast
        raw["safety"] = SCHEMA_2_SAFETY | raw["safety"]
    return config_from_dict(raw, overrides)
