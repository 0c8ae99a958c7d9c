"""`locomotion terrain --png`'s picture: the height map where the terrain lies, a line on every tile
boundary, each column's type and each row's level at the tile centres, drawn as a PNG of its size."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from locomotion.figures import pyplot
from locomotion.terrain import preview
from locomotion.terrain.grid import Terrain


@pytest.fixture
def kept_figures(monkeypatch):
    """The figures that `save_preview` closes, left open to be read, and closed when the test ends."""
    plt = pyplot()
    close = plt.close
    figures: list = []
    monkeypatch.setattr(plt, "close", figures.append)
    yield figures
    for figure in figures:
        close(figure)


@pytest.fixture
def drawn(tmp_path, kept_figures):
    """The figure `save_preview` drew for 2 columns × 3 levels of 2 m tiles (kept open), and its PNG.
    The height map, 9 × 11 samples of 0.5 m from (-0.25, -0.25), reaches past the tiles in x and
    falls short of them in y."""
    heights = np.arange(11 * 9, dtype=float).reshape(11, 9) / 100
    terrain = Terrain(heights, 0.5, (-0.25, -0.25), 2.0, 3, ("flat", "stairs_up"))
    path = tmp_path / "out" / "preview" / "terrain.png"  # folders made for it
    preview.save_preview(terrain, path, "go1-rough: 3 levels x 2 columns")
    (figure,) = kept_figures
    return figure, path, terrain


def test_the_height_map_lies_where_the_terrain_is_with_its_colour_scale(drawn):
    figure, _, terrain = drawn
    ax, colorbar = figure.axes
    (image,) = ax.images
    assert image.get_extent() == pytest.approx([-0.25, 4.25, -0.25, 5.25])  # x0 + 9 · 0.5, y0 + 11 · 0.5
    assert image.origin == "lower" and image.get_cmap().name == "terrain"
    assert np.array_equal(image.get_array(), terrain.heights)  # row 0 at the bottom (origin="lower")
    assert colorbar.get_ylabel() == "height (m)"
    assert colorbar.get_ylim() == pytest.approx((0.0, 0.98))  # the scale spans the map's heights
    assert ax.get_xlim() == pytest.approx((-0.25, 4.25))  # the map is wider than the 2 columns of tiles
    assert ax.get_ylim() == pytest.approx((-0.25, 6.0))  # but lower than their 3 levels
    assert ax.get_title() == "go1-rough: 3 levels x 2 columns"


def test_every_tile_boundary_is_a_line_and_every_column_and_level_is_named(drawn):
    figure, _, _ = drawn
    ax = figure.axes[0]
    vertical = sorted(line.get_xdata()[0] for line in ax.lines if line.get_xdata()[0] == line.get_xdata()[1])
    horizontal = sorted(
        line.get_ydata()[0] for line in ax.lines if line.get_ydata()[0] == line.get_ydata()[1]
    )
    assert vertical == [0.0, 2.0, 4.0] and horizontal == [0.0, 2.0, 4.0, 6.0]
    assert {(line.get_color(), line.get_linewidth()) for line in ax.lines} == {("k", 0.5)}  # thin, black
    assert list(ax.get_xticks()) == [1.0, 3.0] and list(ax.get_yticks()) == [1.0, 3.0, 5.0]  # tile centres
    columns, levels = ax.get_xticklabels(), ax.get_yticklabels()
    assert [label.get_text() for label in columns] == ["flat", "stairs_up"]
    assert [label.get_text() for label in levels] == ["level 0", "level 1", "level 2"]
    assert {(label.get_rotation(), label.get_ha(), label.get_fontsize()) for label in columns} == {
        (60, "right", 8)
    }
    assert {label.get_fontsize() for label in levels} == {8}


def test_the_png_is_the_figure_s_size_at_90_dpi(drawn):
    figure, path, _ = drawn
    width_in, height_in = figure.get_size_inches()
    assert (width_in, height_in) == pytest.approx((2 + 0.6 * 2, 2 + 0.6 * 3))  # grows with the grid
    png = path.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", png[16:24]) == (round(90 * width_in), round(90 * height_in))  # IHDR's size


def test_a_large_grid_s_figure_stops_growing_at_16_by_12_inches(tmp_path, kept_figures):
    """30 × 30 tiles of 2 m over a height map of only 20 × 20 m from (0.5, 0.5), as a terrain without a
    border starts half a sample in: the axes start where the map does and span the tiles."""
    terrain = Terrain(np.zeros((20, 20)), 1.0, (0.5, 0.5), 2.0, 30, tuple(f"type_{c}" for c in range(30)))
    preview.save_preview(terrain, tmp_path / "large.png", "large")
    (figure,) = kept_figures
    assert tuple(figure.get_size_inches()) == pytest.approx((16, 12))
    ax, colorbar = figure.axes
    assert ax.get_xlim() == (0.5, 60.0) and ax.get_ylim() == (0.5, 60.0)
    # a square map: the colour scale is 0.8 of its height
    assert colorbar.get_position().height == pytest.approx(0.8 * ax.get_position().height)
