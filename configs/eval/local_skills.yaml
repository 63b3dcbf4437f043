# Closed-loop evaluation (paper, Sec. VII-C; schema: pipeline/config/schema.py EvalConfig):
# paired local-skill trials of Table II, every method under every condition.
trials_per_cell: 10  # scenes per task (the paper: 10 paired trials per task, method, condition)
conditions: [C0, C1, C2, C3]
tasks: [grasp_rect_block, water_plant, store_block]  # Table II's local skills
methods: [rtc_direct, nominal_time, mpar]
source: policy  # the bundle's trained policy; or oracle (the expert's reference); or lerobot
lerobot_policy: null  # source lerobot: a stock LeRobot pretrained_model folder (docs/stock_lerobot.md)
seed_base: 7000  # scene seeds seed_base .. seed_base + trials_per_cell - 1 (not training scenes)
timeout: 40.0  # simulated s per trial
# Cross-site missions on the missions stage's scenes (Tables I and IV): the full system on
# every scene, the ablations on the scenes of ablation_families.
missions:
  enabled: true
  baseline: true  # the monolithic whole-task policy on the same scenes (Table I)
  baseline_timeout: 90.0  # simulated s per monolithic mission (the expert needs 30-50 s)
  # -G: no relational grounding, -R: no routing, -H: nominal handoff; full+recovery: beyond the
  # paper, the full system with re-observe, re-ground and retry (runtime.recovery)
  variants: [full, -G, -R, -H, full+recovery]
  ablation_families: [store_rect_block, water_plant, water_then_discard]  # Table IV's three
  ablation_per_family: 5  # the paper: 5 paired episodes per task and variant
  source: policy  # the bundle's policy for the local skills; or oracle
  method: mpar
  condition: C0
  skill_timeout: 40.0  # simulated s per local skill with the policy
