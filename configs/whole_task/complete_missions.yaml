# The monolithic whole-task baseline's demonstrations (paper, Sec. VII-A; schema:
# pipeline/config/schema.py WholeTaskConfig): complete cross-site missions executed by the
# expert through the Scene Graph executor, rendered and exported like the local-skill dataset.
families: [water_plant, water_then_discard, discard_empty_bottle, store_rect_block, store_fan_block]
seeds_per_family: 300  # the paper: 1,500 complete-task trajectories
seed_base: 0  # training scenes; the evaluation's mission scenes start at 9000
repo_id: local/uam-whole-task
train_steps: null  # updates of the train group's recipe on it; null: train.steps
