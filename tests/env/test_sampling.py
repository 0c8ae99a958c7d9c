"""Uniform draws in fixed per-column ranges from one `torch.rand` call."""

from __future__ import annotations

import torch

from locomotion.env.sampling import UniformColumns


def test_each_column_is_uniform_in_its_own_range():
    draws = UniformColumns([(0.0, 1.0), (-2.0, -1.0), (5.0, 5.0)], "cpu", torch.Generator().manual_seed(0))
    u = draws(20_000)
    assert u.shape == (20_000, 3)
    for column, (low, high) in enumerate([(0.0, 1.0), (-2.0, -1.0)]):
        assert low <= u[:, column].min() < low + 0.01 and high - 0.01 < u[:, column].max() <= high
        assert abs(u[:, column].mean() - (low + high) / 2) < 0.01  # uniform: the mean is the centre
    assert (u[:, 2] == 5.0).all()  # an empty range gives its value
    assert abs(torch.corrcoef(u[:, :2].T)[0, 1]) < 0.03  # the columns are drawn apart


def test_whole_number_bounds_from_a_task_file_still_draw_float32():
    u = UniformColumns([(0, 2)], "cpu", torch.Generator().manual_seed(0))(1000)  # TOML's [0, 2]
    assert u.dtype == torch.float32 and (u != u.round()).any()
