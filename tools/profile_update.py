"""Where PPO's time goes: collection and update seconds per iteration, a torch.profiler table of
one update, and one rollout's GPU time split into the simulator's Warp kernels, memsets and copies,
and torch's kernels, for a task at a given env count (CUDA).

    python tools/profile_update.py go1-flat [--num-envs 4096] [--iterations 5] [--rows 40] [--graph]
                                            [--set KEY=VALUE ...]
    PYTHONPATH=BASELINE python tools/profile_update.py go1-flat    # the same for another checkout

`--graph` replays the update's mini-batch steps from a CUDA graph, as training does (checkouts
whose PPO has no replayable step, 6584057 among them, are refused).
It drives rsl_rl's algorithm directly (act, env step, process_env_step, compute_returns, update), as
both this commit and earlier ones can, so that two checkouts compare on one machine. Prints the
medians, then the profiler's ops sorted by host time and by device time, and the count of CUDA
kernels one update launches. The rollout runs eagerly here; a captured policy step replays the same
kernels, so their GPU time is what training's replay spends.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import time

import torch
from rsl_rl.runners import OnPolicyRunner
from torch.profiler import ProfilerActivity, profile

from locomotion.cli.common import add_overrides
from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.train.vecenv import RslRlVecEnv

try:
    from locomotion.algos.ppo import rsl_rl_cfg
except ModuleNotFoundError:  # checkouts from before it moved to locomotion.algos.ppo, 6584057 among them
    from locomotion.train.ppo import rsl_rl_cfg  # type: ignore[no-redef]


# the host calls that launch a CUDA kernel (the profiler's GPU events also count copies and memsets)
KERNEL_LAUNCHES = {"cudaLaunchKernel", "cudaLaunchKernelExC", "cuLaunchKernel", "cuLaunchKernelEx"}
WARP_KERNEL_SUFFIX = "_cuda_kernel_forward"  # how Warp names every kernel it generates


def gpu_time_split(prof: profile) -> dict[str, tuple[float, int]]:
    """(milliseconds, count) of the GPU work in Warp's generated kernels (the simulator's), in
    CUDA memsets and copies and Warp's fills (names holding "mem"), and in the other kernels
    (torch's, its own fills and copies among them)."""
    milliseconds = dict.fromkeys(("warp", "memory", "torch"), 0.0)
    counts = dict.fromkeys(milliseconds, 0)
    for event in prof.events():
        if event.device_type != torch.autograd.DeviceType.CUDA:
            continue
        if event.name.endswith(WARP_KERNEL_SUFFIX):
            kind = "warp"
        else:
            kind = "memory" if "mem" in event.name.lower() else "torch"
        milliseconds[kind] += event.device_time_total / 1e3
        counts[kind] += 1
    return {kind: (milliseconds[kind], counts[kind]) for kind in milliseconds}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("task")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--iterations", type=int, default=5, help="timed iterations, after 3 of warm-up")
    parser.add_argument("--rows", type=int, default=40, help="rows of each profiler table")
    parser.add_argument("--graph", action="store_true", help="replay the mini-batch steps from a CUDA graph")
    add_overrides(parser)  # --set, as train's
    args = parser.parse_args()
    if not torch.cuda.is_available():
        parser.error("this profiles the GPU: no CUDA device is available")
    torch.set_float32_matmul_precision("high")  # as train sets it on CUDA
    task = load_task(args.task, tuple(args.overrides))
    vecenv = RslRlVecEnv(LocomotionEnv(task, args.num_envs, device="cuda:0", seed=0))
    cfg = rsl_rl_cfg(task) | {"logger": "tensorboard"}
    with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints both networks
        alg = OnPolicyRunner(vecenv, cfg, log_dir=None, device="cuda:0").alg
    if args.graph:  # as training replays them
        if not hasattr(alg, "mini_batch_step"):
            parser.error("--graph: this checkout's PPO update has no step to replay")
        from locomotion.sim.capture import CapturedStep  # here: older checkouts have no such module

        alg.mini_batch_step = CapturedStep(alg.mini_batch_step, "cuda:0", remedy="drop --graph")
    obs = vecenv.get_observations().clone()
    steps = int(cfg["num_steps_per_env"])

    def collect() -> None:
        nonlocal obs
        with torch.inference_mode():
            for _ in range(steps):
                actions = alg.act(obs)
                next_obs, rewards, dones, extras = vecenv.step(actions)
                alg.process_env_step(next_obs, rewards, dones, extras)
                obs = next_obs
            alg.compute_returns(obs)

    def timed(fn) -> float:
        torch.cuda.synchronize()
        start = time.perf_counter()
        fn()
        torch.cuda.synchronize()
        return time.perf_counter() - start

    for _ in range(3):
        collect()
        alg.update()
    times = [(timed(collect), timed(alg.update)) for _ in range(args.iterations)]
    with profile(activities=[ProfilerActivity.CUDA]) as rollout_prof:
        collect()
        torch.cuda.synchronize()
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        alg.update()
        torch.cuda.synchronize()
    averages = prof.key_averages()
    kernels = sum(a.count for a in averages if a.key in KERNEL_LAUNCHES)
    graphs = sum(a.count for a in averages if a.key == "cudaGraphLaunch")
    print(averages.table(sort_by="self_cpu_time_total", row_limit=args.rows))
    print(averages.table(sort_by="self_device_time_total", row_limit=args.rows))
    print(rollout_prof.key_averages().table(sort_by="self_device_time_total", row_limit=args.rows))
    split = gpu_time_split(rollout_prof)
    warp_ms, warp_count = split["warp"]
    memory_ms, memory_count = split["memory"]
    torch_ms, torch_count = split["torch"]
    print(
        f"one rollout of {steps} policy steps: {warp_ms:.1f} ms of GPU time in {warp_count} Warp kernels "
        f"(the simulator), {memory_ms:.1f} ms in {memory_count} memsets, fills and copies, {torch_ms:.1f} "
        f"ms in {torch_count} other kernels ({torch_count / steps:.0f}, {torch_ms / steps:.2f} ms a step)"
    )
    collection, update = (statistics.median(t) for t in zip(*times, strict=True))
    mode = "graph" if args.graph else "eager"
    print(
        f"{args.task} at {args.num_envs} envs, update {mode}: collection {collection:.3f} s, update "
        f"{update:.3f} s per iteration (medians of {args.iterations}); one update launches {kernels} CUDA "
        f"kernels and {graphs} graphs"
    )


if __name__ == "__main__":
    main()
