# Hydra root of the pipeline configuration (schemas: pipeline/config/schema.py).
#
# `params.yaml` at the repository root is this composition, materialised for
# `dvc repro` (regenerate it with `python -m pipeline.config --write-params`);
# `dvc exp run -S preset=smoke -S scene.n_per_skill=3` recomposes it.
defaults:
  - robot: uam
  - scene: rooms
  - task: local_skills
  - planner: wholebody
  - render: fast
  - dataset: lerobot
  - policy: pi05
  - train: lora
  - aggregate: dagger
  - runtime: mpar
  - mission: cross_site
  - whole_task: complete_missions
  - eval: local_skills
  - tracking: mlflow
  - executor: process
  - _self_
  - preset: default  # experiment preset: smoke (tests), default (README job), paper

# Where the stages read and write; dvc.yaml names the same paths (a test checks).
paths:
  scenes: data/scenes  # USD task scenes + index.json (stage scenes)
  rollouts: data/rollouts  # expert rollouts, kept or rejected, + index.json (stage plan)
  frames: data/frames  # base/wrist images and windows per episode + index.json (stage render)
  dataset: data/dataset  # the LeRobot v3.0 dataset (stage export)
  features: data/features  # the dataset's frozen vision features, one row per frame (stage features)
  policy: models/policy  # checkpoints, the fixed final one, loss curve (stage train)
  aggregate: data/aggregate  # per round: rollouts, dataset, feature store, policy (stage aggregate)
  deployed_policy: models/deployed_policy  # the last round's policy and stats (stage aggregate)
  bundle: models/bundle  # the deployable runtime bundle, and models/bundle.tar (stage bundle)
  missions: data/missions  # cross-site mission scenes (USD) and their scene graphs (stage missions)
  whole_task: data/whole_task  # complete-mission demonstrations: rollouts/, frames/, dataset/ (stage whole_task)
  whole_task_policy: models/whole_task_policy  # the monolithic baseline's checkpoints (stage whole_task_train)
  evaluation: data/eval  # closed-loop trials, one shard each, + index.json (stage evaluate)
  report: reports/evaluate  # report.md with the paper's tables and plots (stage evaluate)
  metrics: metrics

# The foundation demo (scripted grasp + transfer): `make demo`, outside the DAG.
demo:
  task: grasp_bottle  # one of pipeline.constants.SKILLS
  seed: 7
  cruise_speed: 0.8  # m/s cap of the scripted references
