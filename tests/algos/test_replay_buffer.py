"""The replay buffer: wrapping at capacity, n-step returns, and terminations apart from timeouts."""

from __future__ import annotations

import pytest
import torch

from locomotion.algos import sac, td3
from locomotion.algos.replay_buffer import ReplayBuffer
from tests.graph_replay import record

GAMMA = 0.5


def _buffer(capacity: int, n_step: int = 1) -> ReplayBuffer:
    return ReplayBuffer(capacity, 2, {"policy": 1}, 1, n_step, GAMMA, "cpu")


def _add(buffer: ReplayBuffer, t: int, terminated=(False, False), truncated=(False, False)) -> None:
    """Step t of two envs: obs t and 100 + t, actions −obs, reward t + 1."""
    obs = torch.tensor([[t], [100.0 + t]])
    rewards = torch.full((2,), t + 1.0)
    buffer.add({"policy": obs}, -obs, rewards, torch.tensor(terminated), torch.tensor(truncated))


def test_the_ring_keeps_the_newest_steps_and_never_pairs_across_its_seam():
    buffer = _buffer(capacity=3)
    for t in range(5):
        _add(buffer, t)
    assert buffer.size == 3 and buffer.steps == 5
    assert buffer.obs["policy"][:, 0, 0].tolist() == [3.0, 4.0, 2.0]  # slots 0, 1 overwritten by steps 3, 4
    batch = buffer.sample(256)
    s, s_next = batch.obs["policy"][:, 0], batch.next_obs["policy"][:, 0]
    # Windows start at step 2 or 3 (step 4's successor is not stored yet), never at the seam 4 -> 2.
    assert set((s % 100).tolist()) == {2.0, 3.0}
    torch.testing.assert_close(s_next, s + 1)
    torch.testing.assert_close(batch.actions[:, 0], -s)
    torch.testing.assert_close(batch.rewards, s % 100 + 1)
    assert batch.bootstrap.eq(1).all() and batch.discount.eq(GAMMA).all()


def test_a_buffer_not_yet_full_samples_only_the_steps_written():
    buffer = _buffer(capacity=8, n_step=2)
    for t in range(2):
        _add(buffer, t)
    with pytest.raises(AssertionError):  # no step has its n successors stored yet
        buffer.sample(1)
    for t in range(2, 5):
        _add(buffer, t)
    batch = buffer.sample(256)
    s = batch.obs["policy"][:, 0]
    assert set((s % 100).tolist()) == {0.0, 1.0, 2.0}  # slots 5..7 were never written (zeros),
    t = s % 100  # which would break these two-step windows: R = (t + 1) + γ (t + 2), s' = s + 2
    torch.testing.assert_close(batch.rewards, (t + 1) + GAMMA * (t + 2))
    torch.testing.assert_close(batch.next_obs["policy"][:, 0], s + 2)


def test_windows_start_uniformly_over_the_held_steps_that_can_start_one():
    torch.manual_seed(0)
    buffer = _buffer(capacity=7, n_step=3)
    for t in range(10):  # holds steps 3 to 9, wrapped; 3 to 6 can start a window of 3
        _add(buffer, t)
    starts = buffer.sample(40_000).obs["policy"][:, 0] % 100
    counts = torch.bincount(starts.long(), minlength=10)[3:7].float()
    assert counts.sum() == 40_000
    # each of 4 starts: 10,000 expected, a binomial std of about 87
    torch.testing.assert_close(counts, torch.full((4,), 10_000.0), rtol=0, atol=400)


def test_a_recorded_sample_draws_from_the_steps_written_since():
    """A CUDA graph of `sample` (emulated, tests/graph_replay.py) reads the buffer's fill from the
    device: replayed after more steps, and after the ring wrapped, it draws from what it holds then."""
    buffer = _buffer(capacity=4)
    for t in range(2):
        _add(buffer, t)
    recording, batch = record(lambda: buffer.sample(256))
    assert set((batch.obs["policy"][:, 0] % 100).tolist()) == {0.0}  # step 1's successor is not stored
    for t in range(2, 6):
        _add(buffer, t)  # holds steps 2 to 5 now
    recording.replay()
    s = batch.obs["policy"][:, 0]
    assert set((s % 100).tolist()) == {2.0, 3.0, 4.0}
    torch.testing.assert_close(batch.next_obs["policy"][:, 0], s + 1)


def test_n_step_returns_stop_at_the_first_done():
    buffer = _buffer(capacity=8, n_step=3)
    for t in range(6):
        _add(buffer, t, terminated=(False, t == 1))  # env 1 falls at step 1
    batch = buffer.gather(torch.tensor([0, 0, 2]), torch.tensor([0, 1, 1]))
    # env 0 from step 0: R = 1 + γ·2 + γ²·3 = 2.75, bootstrap from s_3 with γ³.
    # env 1 from step 0: R = 1 + γ·2 = 2, and its fall ends the return (no bootstrap).
    # env 1 from step 2, its next episode: R = 3 + γ·4 + γ²·5 = 6.25, bootstrap from s_5 with γ³.
    torch.testing.assert_close(batch.rewards, torch.tensor([2.75, 2.0, 6.25]))
    torch.testing.assert_close(batch.bootstrap, torch.tensor([1.0, 0.0, 1.0]))
    torch.testing.assert_close(batch.discount, torch.tensor([GAMMA**3, GAMMA**2, GAMMA**3]))
    torch.testing.assert_close(batch.next_obs["policy"][:, 0], torch.tensor([3.0, 101.0, 105.0]))


def test_n_step_windows_wrap_the_ring_and_a_timeout_bootstraps_from_its_own_step():
    buffer = _buffer(capacity=5, n_step=3)
    for t in range(7):  # the ring holds steps 2..6; steps 5 and 6 are in slots 0 and 1
        _add(buffer, t, truncated=(t == 4, False))  # env 0 times out at step 4
    batch = buffer.gather(torch.tensor([3, 3]), torch.tensor([0, 1]))
    # env 0 from step 3: R = 4 + γ·5, then the timeout: bootstrap from s_4 itself with γ².
    # env 1 from step 3, across the ring's end: R = 4 + γ·5 + γ²·6 = 8, bootstrap from s_6 with γ³.
    torch.testing.assert_close(batch.rewards, torch.tensor([6.5, 8.0]))
    torch.testing.assert_close(batch.bootstrap, torch.tensor([1.0, 1.0]))
    torch.testing.assert_close(batch.discount, torch.tensor([GAMMA**2, GAMMA**3]))
    torch.testing.assert_close(batch.next_obs["policy"][:, 0], torch.tensor([4.0, 106.0]))


def test_terminations_zero_the_bootstrap_and_timeouts_do_not():
    buffer = _buffer(capacity=4)
    for t in range(3):
        _add(buffer, t, terminated=(False, t == 1), truncated=(t == 1, False))  # env 0 times out, env 1 falls
    batch = buffer.gather(torch.tensor([1, 1]), torch.tensor([0, 1]))
    assert batch.bootstrap.tolist() == [1.0, 0.0]
    # Both bootstrap from their own step's obs s_1, not from the next episode's first obs s_2.
    assert batch.next_obs["policy"][:, 0].tolist() == [1.0, 101.0]

    next_q = torch.tensor([[4.0, 4.0], [6.0, 6.0]])  # Q'_1, Q'_2 of the two transitions
    # TD3: y = r + γ(1 − d) min_j Q'_j, with r = 2 at step 1
    assert td3.td_target(batch.rewards, batch.bootstrap, batch.discount, next_q).tolist() == [4.0, 2.0]
    # SAC: y = r + γ(1 − d)(min_j Q'_j − α log π), α log π = 0.5 · 2
    y = sac.soft_td_target(
        batch.rewards, batch.bootstrap, batch.discount, next_q, torch.full((2,), 2.0), torch.tensor(0.5)
    )
    assert y.tolist() == pytest.approx([3.5, 2.0])


def test_every_tensor_lives_on_the_buffer_s_device():
    # "meta" tensors hold shapes only; one made without the buffer's device would land on the CPU
    buffer = ReplayBuffer(8, 2, {"policy": 1}, 1, 2, GAMMA, "meta")
    meta = torch.zeros(2, device="meta")
    for _ in range(4):
        buffer.add({"policy": meta[:, None]}, meta[:, None], meta, meta.bool(), meta.bool())
    batch = buffer.sample(3)
    held = [*buffer.obs.values(), *(v for v in vars(buffer).values() if isinstance(v, torch.Tensor))]
    drawn = [*batch.obs.values(), *batch.next_obs.values(), batch.actions, batch.rewards, batch.bootstrap]
    assert {t.device.type for t in [*held, *drawn, batch.discount]} == {"meta"}
