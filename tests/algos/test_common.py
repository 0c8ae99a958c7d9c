"""Shared pieces: the normalizer, the Polyak update, the critics' loss, bf16 autocast, compile, the
networks' device and the play actor."""

from __future__ import annotations

import copy
import functools
import math

import pytest
import torch
from torch import nn

from locomotion.algos import ALGORITHMS
from locomotion.algos.common import (
    Critics,
    Normalizer,
    PlayPolicy,
    TanhPolicy,
    critic_loss,
    mlp,
    polyak_update,
)
from locomotion.algos.replay_buffer import ReplayBuffer
from locomotion.config import SACConfig, TD3Config
from locomotion.sim.capture import CapturedStep
from tests.algos.conftest import NUM_ACTIONS, OBS_DIMS, TINY, make_batch


def test_normalizer_statistics_equal_those_of_all_samples_at_once():
    noise = torch.randn(100, 3, generator=torch.Generator().manual_seed(0))
    data = noise * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([0.0, -3.0, 7.0])
    normalizer = Normalizer(3)
    for chunk in data.split([1, 9, 40, 50]):  # uneven batches, the first a single sample
        normalizer.update(chunk)
    torch.testing.assert_close(normalizer.mean, data.mean(0))
    torch.testing.assert_close(normalizer.var, data.var(0, unbiased=False))
    assert normalizer.count == 100
    expected = (data - data.mean(0)) / (data.std(0, unbiased=False) + 1e-2)
    # float32: the third column's mean, near 7, is known to about 1e-6, then divided by its std of 0.1:
    # errors up to about 1.5e-5
    torch.testing.assert_close(normalizer(data), expected, atol=1e-4, rtol=0)


def test_the_normalizer_still_counts_single_samples_after_2_to_the_24():
    # a float32 count loses what is not a multiple of its spacing, 2 at 2²⁴ (2²⁴ + 1 is no float32):
    # odd batch sizes would stop being counted exactly, and the statistics drift from the true ones
    normalizer = Normalizer(1)
    normalizer.count.fill_(2**24)
    normalizer.update(torch.ones(1, 1))
    assert normalizer.count.item() == 2**24 + 1


def test_polyak_averages_parameters_and_copies_buffers():
    online, target = nn.Linear(1, 1), nn.Linear(1, 1)
    for module, value in ((online, 1.0), (target, 0.0)):
        nn.init.constant_(module.weight, value)
        nn.init.constant_(module.bias, value)
        module.register_buffer("statistic", torch.tensor(value))
    polyak_update(online, target, tau=0.1)
    assert target.weight.item() == pytest.approx(0.1) and target.bias.item() == pytest.approx(0.1)
    polyak_update(online, target, tau=0.1)
    assert target.weight.item() == pytest.approx(0.1 + 0.9 * 0.1)  # θ' ← τθ + (1 − τ)θ'
    assert target.statistic.item() == 1.0
    assert online.weight.item() == 1.0
    online.register_buffer("extra", torch.tensor(1.0))  # not the same network any more
    with pytest.raises(ValueError):
        polyak_update(online, target, tau=0.1)


def test_critic_loss_sums_both_critics_mean_squared_errors():
    q = torch.tensor([[1.0, 2.0], [0.0, 4.0]])  # [2 critics, B = 2]
    y = torch.tensor([1.0, 1.0])
    # critic 1: (0² + 1²) / 2 = 0.5; critic 2: (1² + 3²) / 2 = 5
    assert critic_loss(q, y).item() == pytest.approx(5.5)


CONFIGS = {"sac": SACConfig, "td3": TD3Config}


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_updates_under_bf16_autocast_on_the_cpu_match_float32(name, batch):
    losses = {}
    for bf16 in (False, True):
        torch.manual_seed(0)  # the same initial networks, then the same sampled noise
        config = CONFIGS[name](**TINY, bf16=bf16, **({"policy_delay": 1} if name == "td3" else {}))
        algo = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
        before = [p.clone() for p in algo.critic.parameters()]
        losses[bf16] = algo.update(batch)
        assert all(p.dtype == torch.float32 for p in algo.critic.parameters())  # autocast keeps fp32 weights
        assert any(not torch.equal(a, b) for a, b in zip(before, algo.critic.parameters(), strict=True))
    assert {"Loss/critic", "Loss/actor"} <= set(losses[True])
    # bfloat16 keeps 8 bits of mantissa: the losses agree to about 1%, not exactly
    for key, value in losses[False].items():
        assert abs(losses[True][key].item() - value.item()) <= 0.01 * abs(value.item()) + 1e-3, key
    assert losses[True]["Loss/critic"] != losses[False]["Loss/critic"]  # autocast did run in bf16


def test_without_normalization_the_networks_read_raw_observations(batch):
    algo = ALGORITHMS["td3"].load()(
        TD3Config(**TINY, obs_normalization=False), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu"
    )
    algo.observe({"policy": batch.obs["policy"], "critic": batch.obs["critic"]})
    assert not any("normalizer" in key for key in algo.actor.state_dict())
    obs, critic_obs = batch.obs["policy"], batch.obs["critic"]
    torch.testing.assert_close(algo.actor.outputs(obs), algo.actor.net(obs))
    q1 = algo.critic.q[0](torch.cat([critic_obs, batch.actions], dim=1)).squeeze(1)
    torch.testing.assert_close(algo.critic(critic_obs, batch.actions)[0], q1)
    assert math.isfinite(algo.update(batch)["Loss/critic"].item())


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_the_actor_step_computes_the_actor_gradients_and_none_of_the_critic(name, batch):
    config = {"sac": SACConfig, "td3": TD3Config}[name](**TINY, max_grad_norm=0.0)
    algo = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    reference = copy.deepcopy(algo)
    torch.manual_seed(0)  # SAC's loss samples actions: the same noise for both
    loss = reference.compute_actor_loss(batch)
    (loss[0] if name == "sac" else loss).backward()
    torch.manual_seed(0)
    algo.actor_step(batch)
    assert all(p.grad is None for p in algo.critic.parameters())
    for ours, expected in zip(algo.actor.parameters(), reference.actor.parameters(), strict=True):
        torch.testing.assert_close(ours.grad, expected.grad)


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_a_state_dict_restores_every_network_optimizer_and_the_update_count(name, batch):
    config = CONFIGS[name](**TINY)
    algo = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    algo.observe(batch.obs)
    for _ in range(2):
        algo.update(batch)
    parts = {"actor", "critic", "critic_target", "actor_optimizer", "critic_optimizer"}
    parts |= {"temperature", "temperature_optimizer"} if name == "sac" else {"actor_target"}
    # the checkpoint's keys, which resume and play read
    assert set(algo.state_dict()) == {f"{part}_state_dict" for part in parts} | {"updates"}
    copy_ = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    copy_.load_state_dict(algo.state_dict())
    assert copy_.updates == algo.updates == 2
    for part, module in algo.checkpointed().items():
        restored = copy_.checkpointed()[part].state_dict()
        for key, value in module.state_dict().items():
            if isinstance(value, torch.Tensor):
                torch.testing.assert_close(restored[key], value, msg=f"{part}.{key}")
    # and the restored copy takes the same next step (to float noise: torch's AdamW, loaded from its
    # own state dict, steps about 1e-4 away from the original)
    torch.manual_seed(0)
    ours = algo.update(batch)
    torch.manual_seed(0)
    theirs = copy_.update(batch)
    for key, value in ours.items():
        torch.testing.assert_close(theirs[key], value, rtol=1e-3, atol=1e-4, msg=key)


def test_an_mlp_puts_its_activation_between_layers_only():
    net = mlp(3, (8, 4), 2, "elu")
    assert [type(m) for m in net] == [nn.Linear, nn.ELU, nn.Linear, nn.ELU, nn.Linear]
    assert [(m.in_features, m.out_features) for m in net if isinstance(m, nn.Linear)] == [
        (3, 8),
        (8, 4),
        (4, 2),
    ]


def test_the_networks_optimizers_and_normalizers_are_set_up_from_the_config(batch):
    config = TD3Config(**TINY, actor_learning_rate=1e-3, critic_learning_rate=2e-3, weight_decay=0.05)
    algo = ALGORITHMS["td3"].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    for optimizer, lr in ((algo.actor_optimizer, 1e-3), (algo.critic_optimizer, 2e-3)):
        (group,) = optimizer.param_groups
        assert (
            isinstance(optimizer, torch.optim.AdamW) and group["lr"] == lr and group["weight_decay"] == 0.05
        )
    assert {id(p) for p in algo.actor_optimizer.param_groups[0]["params"]} == {
        id(p) for p in algo.actor.parameters()
    }
    # the last actor layer starts small: actions near the default pose
    last = algo.actor.net[-1]
    assert (last.bias == 0).all() and last.weight.std().item() == pytest.approx(0.01, rel=0.5)
    assert algo.actor.get_dummy_inputs()[0].shape == (1, OBS_DIMS["policy"])
    # observe: the actor's normalizer sees the policy group, the critics' the critic group
    algo.observe(batch.obs)
    torch.testing.assert_close(algo.actor.normalizer.mean, batch.obs["policy"].mean(0))
    torch.testing.assert_close(algo.critic.normalizer.mean, batch.obs["critic"].mean(0))
    assert algo.actor.normalizer.count == algo.critic.normalizer.count == len(batch.rewards)
    assert {type(m) for m in algo.checkpointed_modules()} == {TanhPolicy, Critics}


def test_the_policy_is_bound_tanh_of_the_first_outputs_and_play_reads_the_policy_group(batch):
    algo = ALGORITHMS["sac"].load()(
        SACConfig(**TINY, action_bound=2.0), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu"
    )
    obs = batch.obs["policy"]
    with torch.no_grad():
        expected = 2.0 * torch.tanh(algo.actor.outputs(obs)[:, :NUM_ACTIONS])
        torch.testing.assert_close(algo.actor(obs), expected)
        play = PlayPolicy(algo.actor)
        torch.testing.assert_close(play({"policy": obs, "critic": batch.obs["critic"]}), expected)
        for exported in (play.as_jit(), play.as_onnx(verbose=False)):
            # a deep copy: exporting (which turns it to eval mode) leaves the live actor alone
            assert not {id(p) for p in exported.parameters()} & {id(p) for p in algo.actor.parameters()}
            torch.testing.assert_close(exported(obs), expected)
        q = algo.critic(batch.obs["critic"], batch.actions)
        assert q.shape == (2, len(obs))
        torch.testing.assert_close(algo.critic.q1(batch.obs["critic"], batch.actions), q[0])


def test_gradients_are_clipped_to_max_grad_norm(batch):
    algo = ALGORITHMS["td3"].load()(
        TD3Config(**TINY, max_grad_norm=1e-3), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu"
    )
    algo.update(batch)
    norm = torch.cat([p.grad.flatten() for p in algo.critic.parameters()]).norm()
    assert norm.item() == pytest.approx(1e-3, rel=1e-3)  # the unclipped norm is far larger


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_target_networks_take_no_gradient(name):
    algo = ALGORITHMS[name].load()(CONFIGS[name](**TINY), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    for _, target in algo.targets():
        assert not any(p.requires_grad for p in target.parameters())
    for online, _ in algo.targets():
        assert all(p.requires_grad for p in online.parameters())


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_every_network_and_statistic_is_made_on_the_device_asked_for(name):
    # PyTorch's meta device holds shapes only: a tensor made without the device lands on the CPU
    algo = ALGORITHMS[name].load()(CONFIGS[name](**TINY), OBS_DIMS, NUM_ACTIONS, 4, "critic", "meta")
    tensors = [t for module in algo.checkpointed_modules() for t in (*module.parameters(), *module.buffers())]
    assert tensors and {t.device.type for t in tensors} == {"meta"}


@pytest.mark.filterwarnings("ignore:CUDA is not available")  # the autocast disables itself here
def test_bf16_autocast_is_bfloat16_on_cuda_too():
    algo = ALGORITHMS["td3"].load()(TD3Config(**TINY, bf16=True), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    algo.device = "cuda"  # only the autocast's settings are read: torch's own CUDA default is float16
    assert algo.autocast().fast_dtype == torch.bfloat16


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_compile_compiles_both_losses_and_the_update_runs_them(name, batch, monkeypatch):
    calls: list[str] = []

    def compile_(fn):  # a stand-in of torch.compile: each call of a compiled function is recorded
        def compiled(*args, **kwargs):
            calls.append(fn.__name__)
            return fn(*args, **kwargs)

        return compiled

    monkeypatch.setattr(torch, "compile", compile_)
    config = CONFIGS[name](**TINY, compile=True, **({"policy_delay": 1} if name == "td3" else {}))
    algo = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    algo.update(batch)
    assert calls == ["compute_critic_loss", "compute_actor_loss"]


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_play_loads_the_trained_actor_whole(name, batch):
    config = CONFIGS[name](**TINY, action_bound=2.0)
    algo = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    algo.observe(batch.obs)  # normalizer statistics away from their start
    algo.update(batch)
    weights = algo.actor.state_dict()
    play = type(algo).play_actor(None, config, batch.obs, NUM_ACTIONS, weights)
    obs = batch.obs["policy"]
    with torch.no_grad():
        torch.testing.assert_close(play(batch.obs), algo.actor(obs), rtol=0, atol=0)
    with pytest.raises(RuntimeError, match="Missing key"):
        type(algo).play_actor(None, config, batch.obs, NUM_ACTIONS, {})


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_a_state_saved_on_cuda_loads_with_the_settings_of_the_device_it_resumes_on(name, batch):
    """A CUDA run saves fused, capturable optimizers (their step counts on the device); resumed on the
    CPU they step as the CPU's, and the other way round (tests below) as CUDA's."""
    config = CONFIGS[name](**TINY)
    saved = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    for _ in range(2):  # TD3 steps its actor every 2nd update: every optimizer gets a state
        saved.update(batch)
    state = saved.state_dict()
    for key in [k for k in state if k.endswith("optimizer_state_dict")]:
        for group in state[key]["param_groups"]:
            group.update(fused=True, capturable=True)
    resumed = ALGORITHMS[name].load()(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    resumed.load_state_dict(state)
    resumed.update(batch)  # a capturable step would refuse parameters on the CPU
    resumed.update(batch)
    optimizers = [part for part in resumed.checkpointed().values() if isinstance(part, torch.optim.Optimizer)]
    assert len(optimizers) == (3 if name == "sac" else 2) and all(o.state for o in optimizers)
    assert all(not group["fused"] and not group["capturable"] for o in optimizers for group in o.param_groups)


OFF_POLICY_ON_GPU = {
    "sac": SACConfig(**TINY),
    "td3": TD3Config(**TINY),
    "td3-c51": TD3Config(**TINY, distributional=True),
    "td3-bf16": TD3Config(**TINY, bf16=True),  # autocast, without its cache of cast weights
    "td3-clipped-3-step": TD3Config(**TINY, max_grad_norm=1.0, n_step=3),
    "td3-compiled": TD3Config(**TINY, compile=True),
    "ddpg": TD3Config(**TINY, twin_critics=False, target_policy_smoothing=False, policy_delay=1),
}


def updates_on_gpu(name: str, graph: bool) -> tuple[list[dict[str, float]], list[torch.Tensor]]:
    """12 updates of `name` on CUDA, each kind's from a CUDA graph after its warm-ups if `graph`, a
    step of data added before each: their losses, and the networks' weights after them. Then one of
    each kind under `set_sync_debug_mode("error")`, and a state saved on the CPU loaded and stepped."""
    config = OFF_POLICY_ON_GPU[name]
    implementation = ALGORITHMS["sac" if name == "sac" else "td3"].load()
    torch.manual_seed(0)
    algo = implementation(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cuda")
    buffer = ReplayBuffer(32, 4, OBS_DIMS, NUM_ACTIONS, config.n_step, 0.9, "cuda")
    data = torch.Generator(device="cuda").manual_seed(1)

    def add_step() -> None:
        obs = {group: torch.randn(4, d, device="cuda", generator=data) for group, d in OBS_DIMS.items()}
        actions = torch.rand(4, NUM_ACTIONS, device="cuda", generator=data) * 2 - 1
        rewards = torch.randn(4, device="cuda", generator=data)
        falls = torch.rand(4, device="cuda", generator=data) < 0.1
        buffer.add(obs, actions, rewards, falls, torch.zeros_like(falls))

    def update(with_actor: bool) -> dict[str, torch.Tensor]:
        return algo.update_step(buffer.sample(config.batch_size), with_actor)

    steps = {
        kind: CapturedStep(functools.partial(update, kind), "cuda", enabled=graph) for kind in (False, True)
    }
    for _ in range(3):
        add_step()
    losses = []
    for _ in range(12):  # TD3: each kind 2 warm-ups, its recorded update, 3 replays
        add_step()
        losses.append({key: float(value) for key, value in steps[algo.count_update()]().items()})
    kinds = (False, True) if algo.policy_delay > 1 else (True,)
    assert all(steps[kind].captured == graph for kind in kinds)
    weights = [p.detach().clone() for module in algo.checkpointed_modules() for p in module.parameters()]
    torch.cuda.set_sync_debug_mode("error")  # an update of each kind, eager or replayed, reads nothing back
    try:
        for _ in kinds:
            steps[algo.count_update()]()
    finally:
        torch.cuda.set_sync_debug_mode("default")
    saved = implementation(config, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")
    for _ in range(2):  # a state for every optimizer, its step counts on the CPU
        saved.update(make_batch(config.batch_size))
    algo.load_state_dict(saved.state_dict())
    for part in algo.checkpointed().values():
        if isinstance(part, torch.optim.Optimizer):
            assert all(group["fused"] and group["capturable"] for group in part.param_groups)
            assert all(
                state["step"].is_cuda and state["step"].dtype == torch.float32
                for state in part.state.values()
            )
    update(True)  # it steps on CUDA
    return losses, weights


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")
@pytest.mark.parametrize("name", list(OFF_POLICY_ON_GPU))
def test_updates_replayed_from_cuda_graphs_equal_eager_ones_and_never_wait_for_the_gpu(name):
    """Each kind of update (TD3's critic step alone, and with the actor step and targets) records once
    and replays, drawing its batches from a buffer that fills between updates; a state saved on the
    CPU resumes with fused, capturable optimizers."""
    eager_losses, eager_weights = updates_on_gpu(name, graph=False)
    losses, weights = updates_on_gpu(name, graph=True)
    for ours, eager in zip(losses, eager_losses, strict=True):
        assert ours == pytest.approx(eager, rel=1e-5, abs=1e-6)
    for ours, eager in zip(weights, eager_weights, strict=True):
        torch.testing.assert_close(ours, eager)
