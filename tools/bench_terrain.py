"""Physics, height-scan and env-step rates of a terrain task, with its robots on their tiles.

    python tools/bench_terrain.py go1-rough --device cpu --num-envs 16 [--set terrain.resolution=0.1]

`locomotion bench` steps robots on a plane; here the task's env spawns them on the grid (levels
0..max_init_level, a column each) and random actions in ±1 drive them, so the heightfield's contacts
are in the physics rate. The height scan is timed on its own: the bilinear heights of 187 points
per robot, as the `height_scan` term samples them. Worlds whose physics overflowed are counted.
"""

from __future__ import annotations

import argparse

import torch

from locomotion.bench import time_sim
from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.sim.device import device_clock


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("task")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=200, help="policy steps to time")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    env = LocomotionEnv(
        load_task(args.task, tuple(args.overrides)), args.num_envs, device=args.device, seed=0
    )
    decimation = env.cfg.sim.decimation
    seconds = time_sim(env.sim, args.steps, action_range=1.0)
    overflowed = int(env.sim.faults().sum())
    points = torch.rand(args.num_envs, 187, 2, device=env.device) * 8.0  # the 17 × 11 scan of go1-rough
    env.ground_height(points)  # untimed: the kernels' first launches
    start = device_clock(env.device)  # each clock read waits for the GPU: CUDA work is asynchronous
    for _ in range(args.steps):
        env.ground_height(points)
    scan = (device_clock(env.device) - start) / args.steps
    actions = torch.empty(args.num_envs, env.num_actions, device=env.device)
    env.step(actions.uniform_(-1, 1))
    start = device_clock(env.device)
    for _ in range(args.steps):
        env.step(actions.uniform_(-1, 1))
    step = (device_clock(env.device) - start) / args.steps
    terrain = env.sim.scene.terrain
    assert terrain is not None, "a terrain task"
    print(f"task {args.task}  device {env.device}  worlds {args.num_envs}  steps {args.steps}")
    print(f"heightfield {terrain.heights.shape[0]} x {terrain.heights.shape[1]} at {terrain.resolution} m")
    physics = args.num_envs * args.steps * decimation / seconds
    print(f"physics steps/s   {physics:,.0f}  ({overflowed} worlds overflowed)")
    print(f"height scan       {scan * 1e3:.3f} ms per policy step")
    print(f"env steps/s       {args.num_envs / step:,.0f}  (the whole env step, eager)")


if __name__ == "__main__":
    main()
