"""icon.tiles: tiles land in their cells unchanged, labels only where asked, sizes kept."""

from __future__ import annotations

import numpy as np
import pytest

from icon.io import read_image, write_image
from icon.tiles import SHEET_BACKGROUND, contact_sheet, fit_tile, label_tile, tile_grid


def _tiles(n: int, h: int = 20, w: int = 30) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]


def test_tiles_fill_the_grid_row_by_row() -> None:
    tiles = _tiles(5)
    sheet = tile_grid(tiles, columns=3)
    assert sheet.shape == (2 * 20, 3 * 30, 3) and sheet.dtype == np.uint8
    for i, t in enumerate(tiles):
        r, c = divmod(i, 3)
        np.testing.assert_array_equal(sheet[r * 20:(r + 1) * 20, c * 30:(c + 1) * 30], t)
    assert np.all(sheet[20:, 60:] == SHEET_BACKGROUND)  # the empty cell
    # fewer tiles than columns: the sheet is as wide as the tiles, one row
    assert tile_grid(tiles[:2], columns=6).shape == (20, 60, 3)
    assert tile_grid(tiles).shape == (2 * 20, 3 * 30, 3)  # about square by default


def test_labels_go_on_copies_and_only_where_asked() -> None:
    tiles = [np.full((64, 64, 3), 128, np.uint8) for _ in range(3)]
    sheet = tile_grid(tiles, columns=3, labels=["a", "", "c"])
    assert np.all(tiles[0] == 128)  # the inputs are left alone
    corner = np.s_[:24, :24]
    cells = [sheet[:, 64 * k:64 * (k + 1)][corner].astype(int) for k in range(3)]
    white = [bool(np.any(c.min(axis=-1) > 180)) for c in cells]  # anti-aliased glyphs
    black = [bool(np.any(c.max(axis=-1) < 70)) for c in cells]
    assert white == [True, False, True] and black == [True, False, True]  # text + outline
    assert np.all(sheet[:, 64:128] == 128)
    tile = tiles[0].copy()
    label_tile(tile, "frame 12")
    np.testing.assert_array_equal(tile[40:], 128)  # the label stays in the top corner


def test_bad_tiles_are_rejected() -> None:
    with pytest.raises(ValueError, match="one shape"):
        tile_grid([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8)])
    with pytest.raises(ValueError, match="labels"):
        tile_grid(_tiles(2), labels=["a"])
    with pytest.raises(ValueError, match="at least one"):
        tile_grid([])


def test_fit_tile_keeps_the_aspect_and_centres() -> None:
    tall = np.full((100, 20, 3), 255, np.uint8)
    cell = fit_tile(tall, 50, 50)
    assert cell.shape == (50, 50, 3)
    assert np.all(cell[:, 20:30] == 255) and np.all(cell[:, :19] == SHEET_BACKGROUND)


def test_contact_sheet_grid(tmp_path) -> None:
    a = np.zeros((64, 96, 3), dtype=np.uint8)
    b = np.full((32, 48), 200, dtype=np.uint8)
    path_c = tmp_path / "c.png"
    write_image(path_c, np.full((128, 192, 3), (10, 200, 30), dtype=np.uint8))
    out = contact_sheet([a, b, path_c], tmp_path / "sheet.png", columns=2,
                        labels=["a", "b", "c"])
    sheet = read_image(out)
    assert sheet.shape == (2 * 64, 2 * 96, 3)
    np.testing.assert_array_equal(sheet[40:64, 60:96], 0)  # tile a, away from its label
    np.testing.assert_array_equal(sheet[40:64, 150:], 200)  # tile b, resized up
    assert np.all(sheet[100:, 60:96] == [10, 200, 30])  # tile c, resized down
    np.testing.assert_array_equal(sheet[64:, 96:], 40)  # the empty cell
    # a tall image in a wide cell keeps its shape: scaled to the cell's height, centred
    tall = np.full((128, 32, 3), 255, dtype=np.uint8)
    sheet2 = read_image(contact_sheet([a, tall], tmp_path / "sheet2.png"))
    cell = sheet2[:, 96:]
    assert cell.shape == (64, 96, 3)
    assert np.all(cell[:, 40:56] == 255) and np.all(cell[:, :36] == 40)
    with pytest.raises(ValueError, match="labels"):
        contact_sheet([a], tmp_path / "x.png", labels=["a", "b"])
