"""The render stage's contact sheet (``preview.png``): a label band above each row."""

from __future__ import annotations

import numpy as np
from PIL import Image

from pipeline.sim.replay import LABEL_BAND_PX, contact_sheet


class _Shard:
    def __init__(self, name: str, n: int, value: int):
        self.name, self.n, self.value = name, n, value

    def __len__(self) -> int:
        return self.n

    def images(self, i: int):
        img = np.full((16, 16, 3), self.value, np.uint8)
        return img, img


def test_labels_sit_on_their_own_band_and_never_cover_a_frame(tmp_path):
    shards = [_Shard("discard_bottle/0", 5, 200), _Shard("grasp_bottle/0", 2, 120)]
    path = contact_sheet(shards, tmp_path / "preview.png", per_episode=4)
    sheet = np.asarray(Image.open(path).convert("RGB"))
    row = 16
    assert sheet.shape == (2 * (LABEL_BAND_PX + row), 4 * 32, 3)
    first = sheet[LABEL_BAND_PX : LABEL_BAND_PX + row]
    assert (first == 200).all()  # the frames are untouched by any text
    second = sheet[2 * LABEL_BAND_PX + row :]
    assert (second[:, : 2 * 32] == 120).all() and (second[:, 2 * 32 :] == 0).all()  # 2 windows
    band = sheet[:LABEL_BAND_PX]
    assert (band == 24).mean() > 0.5 and (band[..., 0] > 200).any()  # dark, with yellow text
