"""Which scene seeds train and which evaluate: the two sets must never meet.

Every scene is drawn by ``layout_for_seed(skill, seed)``, and the randomiser draws
the room from the seed first, so one seed number gives the same room to every
skill and to the mission scenes built from it.  A seed is therefore counted by its
number alone, whatever skill or mission uses it.  Mission scenes are the first
seeds of a window that join, so the whole window
(:data:`pipeline.constants.MISSION_SEED_WINDOW`) is counted.
"""

from __future__ import annotations

from pipeline import constants as C
from pipeline.config.errors import ConfigError


def _window(start: int, n: int) -> range:
    return range(start, start + n)


def training_seeds(cfg) -> dict[str, range]:
    """Named seed ranges whose scenes train a policy (``cfg`` is a schema ``Config``)."""
    out = {}
    for skill in cfg.task.skills:
        out[f"scene.seeds({skill})"] = _window(cfg.scene.seeds(skill)[0], cfg.scene.n_per_skill)
    out["whole_task"] = _window(cfg.whole_task.seed_base, C.MISSION_SEED_WINDOW)
    agg = cfg.aggregate
    out["aggregate"] = _window(agg.seed_base, agg.rounds * agg.episodes_per_skill)
    return out


def evaluation_seeds(cfg) -> dict[str, range]:
    """Named seed ranges whose scenes evaluate (local trials and mission scenes)."""
    return {
        "eval": _window(cfg.eval.seed_base, cfg.eval.trials_per_cell),
        "mission": _window(cfg.mission.seed_base, C.MISSION_SEED_WINDOW),
    }


def _overlap(a: range, b: range) -> range:
    return range(max(a.start, b.start), min(a.stop, b.stop))


def check_disjoint(cfg) -> None:
    """ConfigError naming the first training and evaluation ranges that share a seed."""
    for train_name, train in training_seeds(cfg).items():
        for eval_name, ev in evaluation_seeds(cfg).items():
            both = _overlap(train, ev)
            if len(both):
                raise ConfigError(
                    f"{train_name} (seeds {train.start}..{train.stop - 1}) and {eval_name} "
                    f"(seeds {ev.start}..{ev.stop - 1}) share seeds {both.start}..{both.stop - 1}:"
                    " training and evaluation scenes must differ (move eval.seed_base or "
                    "mission.seed_base)"
                )
