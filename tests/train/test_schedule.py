"""The learning-rate schedule: warm-up and cosine endpoints, the paper's numbers, LambdaLR."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from pipeline.train.schedule import WarmupCosine, make_scheduler
from pipeline.train.settings import from_json, schedule, to_json
from tests.train.support import recipe

PAPER = WarmupCosine(lr_peak=2.5e-5, lr_final=2.5e-6, warmup_steps=1000, steps=30000)


def test_endpoints_at_the_papers_numbers():
    assert PAPER(0) == pytest.approx(2.5e-5 / 1001, rel=1e-12)
    assert PAPER(999) == pytest.approx(2.5e-5 * 1000 / 1001, rel=1e-12)
    assert PAPER(1000) == pytest.approx(2.5e-5, rel=1e-12)
    assert PAPER(30000) == pytest.approx(2.5e-6, rel=1e-12)
    assert PAPER(40000) == pytest.approx(2.5e-6, rel=1e-12)
    mid = 1000 + 29000 // 2
    assert PAPER(mid) == pytest.approx((2.5e-5 + 2.5e-6) / 2, rel=1e-12)
    assert 2.5e-6 < PAPER(29999) < 2.5e-6 * 1.0001  # the last update, just above lr_final


def test_monotone_up_then_down():
    up = [PAPER(s) for s in range(0, 1001)]
    down = [PAPER(s) for s in range(1000, 30001, 50)]
    assert all(a < b for a, b in itertools.pairwise(up))
    assert all(a > b for a, b in itertools.pairwise(down))


def test_lambda_lr_runs_update_s_at_schedule_s():
    sched = WarmupCosine(1e-3, 1e-4, warmup_steps=3, steps=10)
    p = torch.nn.Parameter(torch.zeros(2))
    opt = torch.optim.AdamW([p], lr=1e-3)
    lr_sched = make_scheduler(opt, sched)
    seen = []
    for _ in range(12):
        seen.append(opt.param_groups[0]["lr"])
        opt.step()
        lr_sched.step()
    assert seen == pytest.approx([sched(s) for s in range(12)], rel=1e-12)
    assert seen[3] == pytest.approx(1e-3) and seen[10] == pytest.approx(1e-4)
    assert math.isclose(sched.lr_factor(3), 1.0)


def test_bad_schedules_and_optimizer_lr_are_refused():
    with pytest.raises(ValueError, match="warmup_steps"):
        WarmupCosine(1e-3, 1e-4, warmup_steps=10, steps=10)
    with pytest.raises(ValueError, match="lr_final"):
        WarmupCosine(1e-3, 1e-2, warmup_steps=1, steps=10)
    opt = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))], lr=5e-4)
    with pytest.raises(ValueError, match="lr_peak"):
        make_scheduler(opt, WarmupCosine(1e-3, 1e-4, 1, 10))


def test_settings_from_the_config_group_and_the_final_step():
    from pipeline.config import load_config

    paper = load_config(["preset=paper"]).train
    assert (paper.steps, paper.batch_size, paper.warmup_steps) == (30000, 32, 1000)
    assert (paper.lr_peak, paper.lr_final, paper.final_step_index) == (2.5e-5, 2.5e-6, 29999)
    assert schedule(paper)(1000) == pytest.approx(2.5e-5)
    default = load_config(["preset=default"]).train
    assert default.steps < paper.steps and default.device == "cpu"
    assert from_json(to_json(paper)) == paper
    assert (paper.betas, paper.eps) == ((0.9, 0.95), 1e-8)  # the class's: not in the YAML
    with pytest.raises(ValueError, match="final_step"):
        recipe(steps=10, batch_size=2, lr_peak=1e-3, lr_final=1e-4, warmup_steps=1, final_step=10)
    with pytest.raises(ValueError, match="holdout_every"):
        recipe(steps=10, batch_size=2, lr_peak=1e-3, lr_final=1e-4, warmup_steps=1, holdout_every=1)
