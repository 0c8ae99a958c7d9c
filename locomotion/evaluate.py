"""Running a policy in the env and measuring its tracking (`run_policy`, `TrackingMetrics`): the
fixed-seed `eval`, and `eval --terrain-matrix` (every terrain type × difficulty). `play` is in
`locomotion/play.py`."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from locomotion.config import TaskConfig, TerrainConfig, check_terrain_grid, eval_num_envs, for_play
from locomotion.deploy import command_label, format_table, number_cell
from locomotion.env.env import LocomotionEnv, StepResult
from locomotion.figures import save_heatmaps
from locomotion.gait import GaitMetrics
from locomotion.policy import policy_for
from locomotion.rollout import Recorder
from locomotion.sim.capture import CapturedStep
from locomotion.terrain.grid import column_types, level_params


class TrackingMetrics:
    """Velocity-tracking errors of each env until its first fall, counted after a warm-up, and how
    far each robot got before that.

    lin-vel error = ‖v*_xy − v_xy‖ (m/s), yaw-rate error = |ω*_z − ω_z| (rad/s), per step, base frame.
    Kept in place on the device, so that `add` can be part of a captured step.
    """

    def __init__(self, env: LocomotionEnv, warmup_steps: int):
        n, device = env.num_envs, env.device
        self.env, self.warmup_steps = env, warmup_steps
        self.step = torch.zeros((), dtype=torch.long, device=device)  # steps counted so far
        self.up = torch.ones(n, dtype=torch.bool, device=device)  # not fallen yet
        self.lin_error = torch.zeros(n, device=device)
        self.yaw_error = torch.zeros(n, device=device)
        self.samples = torch.zeros(n, device=device)
        self.steps_up = torch.zeros(n, device=device)
        self.start_xy = env.state.base_pos[:, :2].clone()
        self.end_xy = self.start_xy.clone()  # the last position before any fall

    def add(self, result: StepResult) -> None:
        """Count the step the env just took. Envs that fell in it were already reset: drop them."""
        env = self.env
        self.step += 1
        # up at this step's start, past the warm-up: the rewards it earned count, a fall's too
        self.stepped = self.up & (self.step > self.warmup_steps)
        self.up &= ~result.terminated
        self.steps_up += self.up
        self.end_xy.copy_(torch.where(self.up[:, None], env.state.base_pos[:, :2], self.end_xy))
        counted = self.up & (self.step > self.warmup_steps)
        self.counted = counted  # this step's, for the gait measures
        commands, lin_vel, ang_vel = env.commands.value, env.state.base_lin_vel, env.state.base_ang_vel
        self.lin_error += (commands[:, :2] - lin_vel[:, :2]).norm(dim=1) * counted
        self.yaw_error += (commands[:, 2] - ang_vel[:, 2]).abs() * counted
        self.samples += counted

    def distance(self) -> torch.Tensor:
        """[N] m from the start to the last position before any fall."""
        return (self.end_xy - self.start_xy).norm(dim=1)

    def summary(self, envs: torch.Tensor | None = None) -> dict[str, float]:
        """Means over `envs` (a bool mask; all by default). The errors are NaN, not 0, when no step
        was counted (every robot fell within the warm-up)."""
        envs = torch.ones_like(self.up) if envs is None else envs
        samples = self.samples[envs].sum()
        return {
            "lin_vel_error": (self.lin_error[envs].sum() / samples).item(),
            "yaw_rate_error": (self.yaw_error[envs].sum() / samples).item(),
            "fall_rate": (~self.up[envs]).float().mean().item(),
            "mean_episode_length_s": (self.steps_up[envs].mean() * self.env.step_dt).item(),
            "distance_m": self.distance()[envs].mean().item(),
        }


class RewardRates:
    """Each reward term's mean rate per second, its weight included, over the steps of each robot
    from the warm-up to its first fall (that step's termination penalty included), kept in place on
    the device. Terms before `only_positive_rewards`' clip of their sum. Training's
    `Episode_Reward/<term>` divides by the nominal episode length instead, so the two differ where
    episodes end early."""

    def __init__(self, env: LocomotionEnv):
        self.env = env
        self.sums = torch.zeros_like(env.rewards.last)  # [N, K] Σ over counted steps of w_i f_i dt
        self.steps = torch.zeros(env.num_envs, device=env.device)

    def add(self, stepped: torch.Tensor) -> None:
        """Add this step's weighted terms for the envs in `stepped` [N] bool."""
        self.sums += self.env.rewards.last * stepped[:, None]
        self.steps += stepped

    def summary(self, envs: torch.Tensor) -> dict[str, float]:
        """{term: Σ w_i f_i dt / (steps added · dt)} over the envs in `envs` [N] bool (NaN if none)."""
        seconds = self.steps[envs].sum() * self.env.step_dt
        rates = (self.sums[envs].sum(dim=0) / seconds).tolist()
        return dict(zip(self.env.rewards.names, rates, strict=True))


def run_policy(
    env: LocomotionEnv,
    checkpoint: Path | str,
    steps: int,
    metrics: TrackingMetrics,
    recorder: Recorder | None = None,
    gait: GaitMetrics | None = None,
    rewards: RewardRates | None = None,
    graph: bool = True,
) -> None:
    """Step `env` with the checkpoint's policy (or a `NO_NETWORK` one, by name); each policy step
    (actions, env step, metrics) is replayed from CUDA graphs on CUDA, unless `graph` is off."""
    policy = policy_for(checkpoint, env)
    obs = env.obs.clone()  # the policy's input, written in place every step

    def policy_step() -> StepResult:
        result = env.step(policy(obs))
        metrics.add(result)
        if gait is not None:
            gait.add(metrics.counted)
        if rewards is not None:
            rewards.add(metrics.stepped)
        obs.update_(result.obs)
        return result

    step = CapturedStep(policy_step, env.device, [env.generator], enabled=graph)
    for _ in range(steps):
        result = step()
        if recorder is not None:  # reads the env's state, so outside the graph
            recorder.add(result)


@dataclass(frozen=True)
class EvalReport:
    task: str
    checkpoint: str
    num_envs: int
    seed: int
    overall: dict[str, float]
    per_command: list[dict[str, float]]  # each with vx, vy, wz and the metrics
    # each reward term's rate per second (`RewardRates`), over all envs and per command as above
    overall_reward_per_s: dict[str, float]
    reward_per_s: list[dict[str, float]]


def eval_env(task: TaskConfig, num_envs: int | None, device: str | None) -> LocomotionEnv:
    """The env of `eval`: fixed seed, no randomization, episodes as long as the evaluation."""
    spec = task.eval
    cfg = for_play(dataclasses.replace(task, episode_length_s=spec.duration_s + task.policy_dt))
    return LocomotionEnv(cfg, eval_num_envs(task, num_envs), device=device, seed=spec.seed)


def evaluate(env: LocomotionEnv, checkpoint: Path, graph: bool = True) -> EvalReport:
    """Env i follows the task's eval command i mod K for `duration_s`; metrics count after `warmup_s`."""
    spec = env.cfg.eval
    n = env.num_envs
    env.generator.manual_seed(spec.seed)
    commands = torch.tensor(spec.commands, device=env.device)
    assignment = torch.arange(n, device=env.device) % len(spec.commands)
    env.commands.hold(torch.ones(n, dtype=torch.bool, device=env.device), commands[assignment])
    env.reset()
    metrics = TrackingMetrics(env, warmup_steps=round(spec.warmup_s / env.step_dt))
    gait, rewards = GaitMetrics(env), RewardRates(env)
    steps = round(spec.duration_s / env.step_dt)
    run_policy(env, checkpoint, steps, metrics, gait=gait, rewards=rewards, graph=graph)
    everyone = torch.ones(n, dtype=torch.bool, device=env.device)
    groups = [
        ({"vx": vx, "vy": vy, "wz": wz}, assignment == k) for k, (vx, vy, wz) in enumerate(spec.commands)
    ]
    per_command = [command | metrics.summary(envs) | gait.summary(envs) for command, envs in groups]
    reward_per_s = [command | rewards.summary(envs) for command, envs in groups]
    overall = metrics.summary() | gait.summary(everyone)
    return EvalReport(
        env.cfg.name,
        str(checkpoint),
        n,
        spec.seed,
        overall,
        per_command,
        rewards.summary(everyone),
        reward_per_s,
    )


GAIT_COLUMNS = (  # key, header, decimals
    ("air_time_s", "air time s", 3),
    ("slip_m_s", "slip m/s", 3),
    ("base_height_m", "height m", 3),
    ("roll_std_rad", "roll std", 3),
    ("pitch_std_rad", "pitch std", 3),
    ("torque_rms_nm", "torque RMS N·m", 2),
    ("power_w", "power W", 1),
    ("cost_of_transport", "CoT", 2),
)


def format_report(report: EvalReport) -> str:
    """The tracking table, as `locomotion sim2sim` prints it too (`deploy.format_table`), the gait
    table (see `locomotion.gait`), then each reward term's rate per second, a row per term."""
    title = f"eval {report.task}  checkpoint {report.checkpoint}  envs {report.num_envs}  seed {report.seed}"
    rows = [(command_label((r["vx"], r["vy"], r["wz"])), r) for r in report.per_command]
    rows.append(("all", report.overall))
    gait = [f"{'gait (vx, vy, wz)':>24}  " + "  ".join(header for _, header, _ in GAIT_COLUMNS)]
    for label, r in rows:
        cells = [number_cell(r[key], len(header), decimals) for key, header, decimals in GAIT_COLUMNS]
        gait.append(f"{label:>24}  " + "  ".join(cells))
    labels = [label for label, _ in rows]
    rewards = [f"{'reward /s':>24}  " + "  ".join(f"{label:>18}" for label in labels)]
    for term in report.overall_reward_per_s:
        rates = [r[term] for r in report.reward_per_s] + [report.overall_reward_per_s[term]]
        rewards.append(f"{term:>24}  " + "  ".join(f"{rate:18.4f}" for rate in rates))
    return "\n".join([format_table(title, rows), *gait, *rewards])


def terrain_matrix(
    task: TaskConfig, checkpoint: Path, envs_per_cell: int | None, device: str | None, graph: bool = True
) -> list[dict]:
    """Every tile type × difficulty level, `terrain_envs_per_cell` robots each, all following the
    fixed `terrain_command` for `terrain_duration_s` from the tile's centre, without randomization.

    A robot succeeds if it never falls and gets at least `success_progress` of the commanded
    distance. Returns one row per cell: type, level, success_rate, fall_rate, distance_m and the
    tracking errors.
    """
    spec = task.eval
    check_terrain_grid(task)
    cfg = for_play(dataclasses.replace(task, episode_length_s=spec.terrain_duration_s + task.policy_dt))
    per_cell = envs_per_cell or spec.terrain_envs_per_cell
    types = list(dict.fromkeys(column_types(task.terrain)))  # each type once, in grid order
    cells = [(name, level) for name in types for level in range(task.terrain.num_levels)]
    env = LocomotionEnv(cfg, len(cells) * per_cell, device=device, seed=spec.seed)
    cell = torch.arange(env.num_envs, device=env.device) // per_cell
    first_column = {name: column_types(task.terrain).index(name) for name in types}
    level = torch.tensor([lv for _, lv in cells], device=env.device)[cell]
    column = torch.tensor([first_column[name] for name, _ in cells], device=env.device)[cell]
    assert env.terrain_curriculum is not None  # a grid task has one
    env.terrain_curriculum.pin(level, column)
    everyone = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)
    env.commands.hold(everyone, torch.tensor(spec.terrain_command, device=env.device))
    env.reset()
    metrics = TrackingMetrics(env, warmup_steps=round(spec.warmup_s / env.step_dt))
    run_policy(env, checkpoint, round(spec.terrain_duration_s / env.step_dt), metrics, graph=graph)
    commanded = float(torch.tensor(spec.terrain_command[:2]).norm()) * spec.terrain_duration_s
    distance = metrics.distance()
    success = metrics.up & (distance >= spec.success_progress * commanded)
    rows = []
    for k, (name, lv) in enumerate(cells):
        envs = cell == k
        rows.append(
            {
                "type": name,
                "level": lv,
                "success_rate": success[envs].float().mean().item(),
                **metrics.summary(envs),
            }
        )
    return rows


def held_out(
    task: TaskConfig,
    checkpoint: Path,
    terrains: dict[str, TerrainConfig],
    envs_per_terrain: int | None,
    device: str | None,
    graph: bool = True,
) -> list[dict]:
    """The terrain matrix's walk on each held-out terrain (spec -> one-tile terrain, see
    `locomotion.terrain.held_out`): one row per spec with its tile parameters, success_rate,
    fall_rate, distance_m and the tracking errors."""
    rows = []
    for spec, terrain in terrains.items():
        (cell,) = terrain_matrix(
            dataclasses.replace(task, terrain=terrain), checkpoint, envs_per_terrain, device, graph
        )
        name = cell.pop("type")
        del cell["level"]
        rows.append({"terrain": spec, "params": level_params(terrain, name, 0.0), **cell})
    return rows


def format_held_out(task: TaskConfig, checkpoint: Path, rows: list[dict]) -> str:
    spec = task.eval
    vx, vy, wz = spec.terrain_command
    lines = [
        f"held-out terrains {task.name}  checkpoint {checkpoint}  command ({vx:g}, {vy:g}, {wz:g}) "
        f"for {spec.terrain_duration_s:g} s",
        f"{'terrain':>36}  success  falls  distance m  lin-vel err",
    ]
    for r in rows:
        lines.append(
            f"{r['terrain']:>36}  {r['success_rate']:7.2f}  {r['fall_rate']:5.2f}  {r['distance_m']:10.2f}  "
            f"{number_cell(r['lin_vel_error'], 11, 3)}"
        )
    return "\n".join(lines)


def json_text(data: Any) -> str:
    """Strict JSON of a report, with NaN (an error no step measured) as null."""

    def strict(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strict(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [strict(v) for v in x]
        return None if isinstance(x, float) and math.isnan(x) else x

    return json.dumps(strict(data), indent=2, allow_nan=False) + "\n"


def save_terrain_matrix(rows: list[dict], out_dir: Path, title: str) -> list[Path]:
    """terrain_matrix.csv, .json and a heatmap .png of success by type × level, in `out_dir`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "terrain_matrix.csv", out_dir / "terrain_matrix.json", out_dir / "terrain_matrix.png"]
    with open(paths[0], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    paths[1].write_text(json_text(rows))
    save_heatmaps({title: rows}, paths[2])
    return paths
