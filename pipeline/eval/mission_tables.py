"""The paper's mission tables from mission-trial index entries (Sec. VII-A/D, Tables I and IV).

Entries are :func:`pipeline.eval.missions.mission_summary` records (mission,
seed, variant, success, interface_success, counts {stage: [ok, entered]},
nav_collision, failure [stage, reason]).

* :func:`cross_site_table` - Table I: per family, the full system's mission
  successes (and the monolithic whole-task baseline's where it was run), the
  overall count with its Wilson interval;
* :func:`ablation_table` - Table IV: per variant over the paired ablation
  scenes, stage-level successes over entries (grounding per reference,
  transfer per Navigate, handoff per completed transfer, local per skill
  invoked), episode-level interface success (:func:`interface_ok`), per-family
  and overall mission success, and navigation collisions;
* :func:`mission_failures` - every failed mission by the stage it failed in and
  a coarse reason;
* :func:`detection_table` - every local-skill try's first onboard detection against
  the success predicate's verdict (:func:`confusion`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence

from pipeline.eval.stats import wilson
from pipeline.runtime.episode.detect import KINDS

STAGES = ("grounding", "transfer", "handoff", "local")
RECOVERY = "full+recovery"  # beyond the paper: the full system with re-observe and retry
FULL_VARIANTS = ("full", RECOVERY)  # run on every mission scene (the ablations: on some)
VARIANT_NAMES = {"full": "Full", "-G": "-G", "-R": "-R", "-H": "-H", RECOVERY: "Full + recovery"}
FAMILY_NAMES = {
    "water_plant": "Water plant",
    "water_then_discard": "Water and discard",
    "discard_empty_bottle": "Discard empty bottle",
    "store_rect_block": "Store rectangular block",
    "store_fan_block": "Store fan-shaped block",
}
# Table I and IV of the paper
PAPER_CROSS_SITE = {
    "water_plant": ("0/10", "5/10"),
    "water_then_discard": ("0/10", "3/10"),
    "discard_empty_bottle": ("0/10", "6/10"),
    "store_rect_block": ("0/10", "4/10"),
    "store_fan_block": ("0/10", "3/10"),
    "overall": ("0/50", "21/50"),
}
PAPER_ABLATION = {  # -G, -R, -H, Full
    "grounding": ("20/35", "35/35", "35/35", "35/35"),
    "transfer": ("N/A", "27/34", "35/35", "34/35"),
    "handoff": ("N/A", "26/27", "26/35", "34/34"), "local": ("N/A", "16/26", "15/26", "26/34"),
    "interface": ("0/15", "8/15", "7/15", "14/15"),
    "store_rect_block": ("0/5", "1/5", "0/5", "2/5"), "water_plant": ("0/5", "2/5", "1/5", "4/5"),
    "water_then_discard": ("0/5", "1/5", "1/5", "3/5"),
    "mission": ("0/15", "4/15", "2/15", "9/15"), "nav_collision": ("N/A", "4/15", "1/15", "1/15"),
}  # fmt: skip
PAPER_VARIANTS = ("-G", "-R", "-H", "full")
SHOWN_VARIANTS = (*PAPER_VARIANTS, RECOVERY)  # Table IV's columns, ours beside the paper's
DETECTIONS = (*KINDS, "none")  # the confusion table's rows: the first detection's kind
VERDICTS = ("success", "failure")  # its columns: the predicate's verdict


def _of(entries, **match) -> list[Mapping]:
    return [e for e in entries if all(e.get(k) == v for k, v in match.items())]


def cross_site_table(
    entries: Sequence[Mapping], families: Sequence[str], baseline: Sequence[Mapping] = ()
) -> dict:
    """{"family": {family: {"ours": Proportion, "baseline": Proportion | None}}, "overall": ...}."""
    out: dict = {"family": {}}
    for f in families:
        ours = _of(entries, mission=f, variant="full")
        base = _of(baseline, mission=f)
        rec = _of(entries, mission=f, variant=RECOVERY)
        out["family"][f] = {
            "ours": wilson(sum(bool(e["success"]) for e in ours), len(ours)),
            "baseline": wilson(sum(bool(e["success"]) for e in base), len(base)) if base else None,
            "recovery": _rate(rec),
        }
    full = _of(entries, variant="full")
    out["overall"] = {
        "recovery": _rate(_of(entries, variant=RECOVERY)),
        "ours": wilson(sum(bool(e["success"]) for e in full), len(full)),
        "baseline": wilson(sum(bool(e["success"]) for e in baseline), len(baseline))
        if baseline
        else None,
    }
    return out


def _rate(entries: Sequence[Mapping]):
    """Wilson proportion of the successes in ``entries``, None when there are none."""
    return wilson(sum(bool(e["success"]) for e in entries), len(entries)) if entries else None


def _local_tries(entries: Sequence[Mapping]) -> float:
    """Local-skill tries per mission (the ``local`` records entered)."""
    tries = [(e.get("counts") or {}).get("local", [0, 0])[1] for e in entries]
    return sum(tries) / len(tries) if tries else 0.0


def recovery_table(entries: Sequence[Mapping]) -> dict:
    """The ``full+recovery`` trials beside ``full`` on the same scenes: mission success of
    both, retries (per mission, what triggered each, whether it got to try again) and the
    success of the tries after a retry."""
    rec = _of(entries, variant=RECOVERY)
    scenes = {(e["mission"], e["seed"]) for e in rec}
    full = [e for e in _of(entries, variant="full") if (e["mission"], e["seed"]) in scenes]
    retries = [r for e in rec for r in e.get("retries") or []]
    tried = [r["then"] for r in retries if r["then"] is not None]
    return {
        "success": wilson(sum(bool(e["success"]) for e in rec), len(rec)),
        "full": wilson(sum(bool(e["success"]) for e in full), len(full)),
        "missions_retrying": (sum(bool(e.get("retries")) for e in rec), len(rec)),
        "retries": len(retries),
        "attempts": (_local_tries(full), _local_tries(rec)),
        "triggers": dict(Counter(str(r["trigger"]) for r in retries).most_common()),
        "not_retried": dict(Counter(r["reason"] for r in retries if not r["ok"]).most_common()),
        "second_try": (sum(bool(t) for t in tried), len(tried)),
    }


def interface_ok(entry: Mapping) -> bool:
    """Table IV's interface success: no entered grounding, transfer or handoff failed and no
    navigation collision (a local failure, even one that ends the mission, is not the
    interface's)."""
    counts = entry.get("counts") or {}
    grounded = counts.get("grounding", [0, 0])
    entered_ok = all(ok == n for ok, n in (counts.get(s, [0, 0]) for s in STAGES[:3]))
    return bool(grounded[1]) and entered_ok and not entry.get("nav_collision")


def paired_scenes(entries: Sequence[Mapping], variants: Sequence[str]) -> set[tuple[str, int]]:
    """The (mission, seed) scenes every variant ran on."""
    by = [{(e["mission"], e["seed"]) for e in _of(entries, variant=v)} for v in variants]
    return set.intersection(*by) if by else set()


def ablation_table(
    entries: Sequence[Mapping], families: Sequence[str], variants: Sequence[str]
) -> dict:
    """{variant: {stage: (ok, entered), "interface"/"mission"/family/"nav_collision": (k, n)}}."""
    scenes = paired_scenes(entries, variants)
    out = {}
    for v in variants:
        runs = [e for e in _of(entries, variant=v) if (e["mission"], e["seed"]) in scenes]
        row: dict = {}
        for s in STAGES:
            ok = sum((e.get("counts") or {}).get(s, [0, 0])[0] for e in runs)
            entered = sum((e.get("counts") or {}).get(s, [0, 0])[1] for e in runs)
            row[s] = (ok, entered)
        row["interface"] = (sum(interface_ok(e) for e in runs), len(runs))
        for f in families:
            fr = [e for e in runs if e["mission"] == f]
            row[f] = (sum(bool(e["success"]) for e in fr), len(fr))
        row["mission"] = (sum(bool(e["success"]) for e in runs), len(runs))
        row["nav_collision"] = (sum(bool(e.get("nav_collision")) for e in runs), len(runs))
        out[v] = row
    return out


def _reason_class(stage: str, reason: str) -> str:
    r = reason.lower()
    for key, name in (
        ("collision", "collision"),
        ("payload", "payload_loss"),
        ("ambiguous", "ambiguous"),
        ("the mission means", "wrong_instance"),
        ("no instance", "no_instance"),
        ("no candidate", "no_region"),
        ("lies in no free-space", "start_outside"),
        ("infeasible", "infeasible"),
        ("not settled", "not_settled"),
        ("missed grasp", "missed_grasp"),  # the onboard monitor's, where it ended the try
        ("stalled", "stalled"),
        ("not grasped", "acquisition_miss"),
        ("not commanded", "gripper_not_closed"),
        ("drop", "drop"),
        ("released", "release"),
        ("pour", "pour"),
        ("cannot plan", "planning"),
        ("warning", "mujoco_warning"),
    ):
        if key in r:
            return name
    return "timeout" if stage == "local" else "other"


def mission_failures(entries: Sequence[Mapping]) -> dict[str, dict[str, int]]:
    """{variant: {"<stage>: <reason class>": count}} over the failed missions."""
    out: dict[str, Counter] = {}
    for e in entries:
        if e["success"]:
            continue
        stage, reason = (e.get("failure") or ["mission", "a milestone was not observed"])[:2]
        cls = "crash" if stage == "crash" else _reason_class(stage, str(reason))
        out.setdefault(e["variant"], Counter())[f"{stage}: {cls}"] += 1
    return {v: dict(c.most_common()) for v, c in out.items()}


def confusion(tries: Iterable[tuple[str | None, bool]]) -> dict[str, dict[str, int]]:
    """(first detected kind or None, the predicate held) pairs -> {kind: {verdict: count}}."""
    count = Counter((first or "none", VERDICTS[not ok]) for first, ok in tries)
    return {k: {v: count[(k, v)] for v in VERDICTS} for k in DETECTIONS}


def detection_table(entries: Sequence[Mapping]) -> dict[str, dict[str, int]]:
    """The confusion of every mission trial's local-skill tries (``local_tries``)."""
    return confusion((t["first"], t["ok"]) for e in entries for t in e.get("local_tries") or [])


def detection_rates(table: Mapping[str, Mapping[str, int]]) -> dict[str, float | None]:
    """Of the failed tries, the share with a detection; of the successful, the share with a
    (false) one; None where there were no such tries."""
    out = {}
    for name, verdict in (("detection_recall", "failure"), ("detection_false_alarm", "success")):
        n = sum(row[verdict] for row in table.values())
        out[name] = round((n - table["none"][verdict]) / n, 4) if n else None
    return out
