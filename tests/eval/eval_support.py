"""Shared by the evaluation's tests: the overrides of the smallest oracle evaluation."""

from __future__ import annotations

# smoke preset, the oracle, one task, method and condition; missions: two variants, one family
ORACLE_SMOKE = (
    "preset=smoke",
    "eval.source=oracle",
    "eval.tasks=[store_block]",
    "eval.methods=[mpar]",
    "eval.conditions=[C0]",
    "eval.missions.source=oracle",
    "eval.missions.variants=[full,-R]",
    "eval.missions.ablation_families=[water_plant]",
)
