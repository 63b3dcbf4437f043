# Closed-loop data aggregation (schema: pipeline/config/schema.py AggregateConfig): each round
# rolls the last policy out on fresh training scenes through the runtime as evaluated,
# relabels every 0.25 s window with the expert, appends it to the dataset and retrains.
rounds: 1
episodes_per_skill: 40  # rollouts per skill and round
seed_base: 20000  # round r: seeds seed_base + (r - 1) * episodes_per_skill .. (not evaluation's)
conditions: [C0, C1, C2, C3]  # one drawn per rollout from its seed
method: mpar
timeout: 20.0  # simulated s per rollout (the expert needs 8-14 s)
replan_check_every: 4  # every 4th rollout: the relabel against a full replan from a visited state
