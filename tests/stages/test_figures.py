"""Every figure the smoke DAG draws is a picture: not blank, not one colour, not empty axes.

The figures: the report's (success, phase error, approach, diagnostic, missions, aggregation
rounds), the render stage's contact sheets, the loss curves, the aggregation's rounds plot
and each mission trial's plot.  "Not blank" is measured on the pixels: enough distinct
colours and enough ink (pixels unlike the background).  A figure with nothing to draw says
"no data" on it (``tests/eval/test_report.py``), which also passes.
"""

from __future__ import annotations

import numpy as np

WHERE = ("reports", "models", "data")
EXPECTED = {  # at least these, by name
    "success.png", "phase_error.png", "approach.png", "diagnostic.png", "preview.png",
    "loss_curve.png", "rounds.png", "mission.png", "mission_water_plant.png",
}  # fmt: skip


def _figures(root):
    out = []
    for top in WHERE:
        for p in sorted((root / top).rglob("*.png")):
            if p.parent.name in ("base", "wrist"):  # the rendered camera frames, not figures
                continue
            out.append(p)
    return out


def measure(path) -> tuple[tuple[int, int], int, float]:
    """(height and width, distinct colours, share of pixels unlike the commonest one)."""
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB"))
    flat = img.reshape(-1, 3).astype(int)
    values, counts = np.unique(flat, axis=0, return_counts=True)
    ink = float((np.abs(flat - values[counts.argmax()]).sum(axis=1) > 30).mean())
    return img.shape[:2], len(values), ink


def drawn(path) -> bool:
    (h, w), colours, ink = measure(path)
    return min(h, w) >= 50 and colours >= 16 and ink >= 0.01


def test_every_figure_is_drawn(smoke_run):
    figures = _figures(smoke_run.root)
    assert EXPECTED <= {p.name for p in figures}, sorted({p.name for p in figures})
    for path in figures:
        assert drawn(path), (path.relative_to(smoke_run.root), measure(path))


def test_the_measure_refuses_blank_and_single_colour_figures(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(0)
    img = np.full((200, 300, 3), 255, np.uint8)
    Image.fromarray(img).save(tmp_path / "blank.png")
    img[50:60, :] = (40, 90, 200)
    Image.fromarray(img).save(tmp_path / "two_colours.png")
    img[100:150, 20:200] = rng.integers(0, 255, (50, 180, 3), dtype=np.uint8)
    Image.fromarray(img).save(tmp_path / "drawn.png")
    assert not drawn(tmp_path / "blank.png") and not drawn(tmp_path / "two_colours.png")
    assert drawn(tmp_path / "drawn.png")
