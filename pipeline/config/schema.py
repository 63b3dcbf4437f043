"""Typed schemas of the Hydra configuration (``configs/``).

One frozen dataclass per config group; :class:`Config` is the whole tree.  The ``runtime``
group's classes are :mod:`pipeline.config.runtime_schema`'s, the shared value checks
:mod:`pipeline.config.checks`'.
:func:`pipeline.config.validate.build` turns a composed mapping into these
records, refusing unknown keys and wrong types with the key's dotted path and
a close-match suggestion.  Cross-field checks live in ``__post_init__`` (the
OpenPI convention).  Groups whose stage does not exist yet hold the settings
the paper fixes, so the ``paper`` preset can already state them; their issues
will grow them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pipeline import constants as C
from pipeline.config.checks import known, positive
from pipeline.config.errors import ConfigError
from pipeline.config.runtime_schema import RuntimeConfig
from pipeline.config.seeds import check_disjoint

MAX_IMAGE_SIDE = 4096  # px: MuJoCo's offscreen buffer and the 2-core CPU's sane limit


@dataclass(frozen=True)
class PathsConfig:
    """Where the stages read and write (relative to the repository root, as in dvc.yaml)."""

    scenes: str
    rollouts: str
    frames: str
    dataset: str
    features: str  # the dataset's frozen vision features (the features stage)
    policy: str
    aggregate: str  # the aggregation rounds: rollouts, datasets, feature stores, policies
    deployed_policy: str  # the policy the bundle ships: the last round's (stage aggregate)
    bundle: str  # the runtime bundle folder; its tar is ``<bundle>.tar``
    missions: str  # the missions stage's cross-site scenes and their scene graphs
    whole_task: str  # complete-mission demonstrations: rollouts, frames, dataset (baseline)
    whole_task_policy: str  # the monolithic whole-task policy's checkpoints (baseline)
    evaluation: str  # the evaluate stage's trial shards and index
    report: str  # the evaluate stage's report (markdown and plots)
    metrics: str

    def metrics_file(self, stage: str) -> str:
        """``metrics/<stage>.json``: every figure of the stage (the full detail)."""
        return f"{self.metrics}/{stage}.json"

    def headline_file(self, stage: str) -> str:
        """``metrics/headline/<stage>.json``: the stage's few headline figures, the file
        DVC shows (dvc.yaml ``metrics:``)."""
        return f"{self.metrics}/headline/{stage}.json"


@dataclass(frozen=True)
class RobotConfig:
    """The UAM model; ``pipeline.robot.params.DEFAULT_PARAMS`` is the only one so far."""

    name: Literal["uam"]


@dataclass(frozen=True)
class TaskConfig:
    """Which local skills and missions the pipeline covers."""

    skills: tuple[str, ...]
    missions: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.skills:
            raise ConfigError("task.skills must name at least one skill")
        known("task", "skills", self.skills, C.SKILLS)
        known("task", "missions", self.missions, C.MISSIONS)


@dataclass(frozen=True)
class SceneConfig:
    """Randomised task scenes: ``n_per_skill`` seeds per skill from ``first_seed``."""

    n_per_skill: int
    first_seed: int
    seed_stride: int  # skill k of pipeline.constants.SKILLS uses first_seed + k * seed_stride + i
    max_retries: int

    def __post_init__(self) -> None:
        positive("scene", self, "n_per_skill", "max_retries")
        if self.seed_stride < self.n_per_skill:
            raise ConfigError(
                f"scene.seed_stride ({self.seed_stride}) must be >= scene.n_per_skill "
                f"({self.n_per_skill}) so that skills never share a seed"
            )

    def seeds(self, skill: str) -> list[int]:
        """The seeds of ``skill``; stable whichever subset ``task.skills`` names."""
        start = self.first_seed + C.SKILLS.index(skill) * self.seed_stride
        return list(range(start, start + self.n_per_skill))


@dataclass(frozen=True)
class PlannerConfig:
    """Expert whole-body planner and its MuJoCo execution (the plan stage)."""

    name: Literal["wholebody"]
    record_every: int  # physics steps between recorded states; must divide the 0.25 s window
    settle: float  # s held at the final reference after the plan ends
    perturb: float  # m, peak base offset tracked during the approach (DART-style; 0: off)

    def __post_init__(self) -> None:
        positive("planner", self, "record_every")
        if self.settle < 0:
            raise ConfigError(f"planner.settle must be >= 0, got {self.settle!r}")
        if not 0 <= self.perturb <= 0.2:
            raise ConfigError(f"planner.perturb must be in [0, 0.2] m, got {self.perturb!r}")
        steps = C.CHUNK_DT / (self.record_every * C.PHYSICS_TIMESTEP)
        if abs(steps - round(steps)) > 1e-9:
            raise ConfigError(
                f"planner.record_every ({self.record_every} steps of {C.PHYSICS_TIMESTEP} s) must "
                f"divide the window spacing of {C.CHUNK_DT} s, e.g. 5, 25 or 125"
            )


@dataclass(frozen=True)
class RenderConfig:
    """Base and wrist cameras: preset of ``pipeline.sim.render`` and image size."""

    preset: Literal["fast", "quality"]
    width: int
    height: int

    def __post_init__(self) -> None:
        positive("render", self, "width", "height")
        for name in ("width", "height"):
            if getattr(self, name) > MAX_IMAGE_SIDE:
                raise ConfigError(
                    f"render.{name} must be <= {MAX_IMAGE_SIDE} px, got {getattr(self, name)}"
                )


@dataclass(frozen=True)
class DatasetConfig:
    """The LeRobot v3.0 export: repository id, window budget, frame rate, video codec."""

    repo_id: str  # "<user or org>/<name>": the local id, and the hub's when published
    target_windows: int | None  # at most this many, whole episodes in order (None: all)
    fps: int  # must be 1 / CHUNK_DT: one frame per window
    vcodec: Literal["libsvtav1", "h264", "libx264"]

    def __post_init__(self) -> None:
        if self.repo_id.count("/") != 1 or not all(self.repo_id.split("/")):
            raise ConfigError(f"dataset.repo_id must look like 'owner/name', got {self.repo_id!r}")
        if self.target_windows is not None:
            positive("dataset", self, "target_windows")
        if abs(self.fps * C.CHUNK_DT - 1.0) > 1e-9:
            raise ConfigError(
                f"dataset.fps must be {round(1 / C.CHUNK_DT)} (one frame per {C.CHUNK_DT} s "
                f"window), got {self.fps}"
            )


@dataclass(frozen=True)
class PolicyConfig:
    """The VLA (paper, Sec. IV): ``pi05`` (LoRA 16 on PaliGemma, 32 on the action expert)
    or ``compact`` (MiniLM + EfficientNet-Lite0 + a flow-matching expert, for the CPU).

    ``lora_rank_language`` is MiniLM's LoRA rank for ``compact``; the ``d_model`` /
    ``expert_*`` sizes are ``compact``'s, ``pretrained`` / ``dtype`` /
    ``gradient_checkpointing`` are ``pi05``'s (:func:`pipeline.policy.settings.policy_kwargs`).
    """

    name: Literal["compact", "pi05"]
    lora_rank_language: int
    lora_rank_action_expert: int
    flow_steps: int  # Euler steps of flow sampling
    d_model: int
    expert_layers: int
    expert_heads: int
    context_layers: int  # compact: self-attention layers over the conditioning tokens (0: none)
    pretrained: str | None  # pi05: local checkpoint folder or hub id (None: tiny random)
    dtype: Literal["float32", "bfloat16"]
    gradient_checkpointing: bool
    velocity_dropout: float  # compact: share of training samples with v^B hidden (1: always)
    vision_grid: int  # compact: EfficientNet's map pooled to grid x grid tokens per camera
    vision_layer: Literal["head", "mid", "early"]  # compact: the final map, block 10's or 4's
    sample_noise_scale: float  # compact: sampling's initial noise scale (0: deterministic)
    keypoints: int  # compact: instruction-conditioned spatial-softmax keypoints per camera

    def __post_init__(self) -> None:
        if not 0.0 <= self.velocity_dropout <= 1.0:
            raise ConfigError(
                f"policy.velocity_dropout must be in [0, 1], got {self.velocity_dropout}"
            )
        if self.lora_rank_language < (1 if self.name == "pi05" else 0):
            raise ConfigError(
                f"policy.lora_rank_language must be >= {1 if self.name == 'pi05' else 0} for "
                f"{self.name} (compact: 0 freezes MiniLM), got {self.lora_rank_language}"
            )
        positive("policy", self, "lora_rank_action_expert", "flow_steps", "d_model")
        positive("policy", self, "expert_layers", "expert_heads", "vision_grid")
        if self.context_layers < 0:
            raise ConfigError(f"policy.context_layers must be >= 0, got {self.context_layers}")
        if self.keypoints < 0:
            raise ConfigError(f"policy.keypoints must be >= 0 (0: none), got {self.keypoints}")
        if not 0.0 <= self.sample_noise_scale <= 1.0:
            raise ConfigError(
                f"policy.sample_noise_scale must be in [0, 1], got {self.sample_noise_scale}"
            )
        if self.d_model % self.expert_heads:
            raise ConfigError(
                f"policy.d_model ({self.d_model}) must be a multiple of policy.expert_heads "
                f"({self.expert_heads})"
            )


@dataclass(frozen=True)
class TrainConfig:
    """Fine-tuning recipe: AdamW, cosine decay after a linear warm-up (paper, Sec. IV).

    The final checkpoint is the fixed ``final_step`` (None: ``steps - 1``, the paper's
    step 29,999), never one picked by evaluation.  Every ``holdout_every``-th episode
    is held out for the offline action-prediction error (0: none).  It is
    :func:`pipeline.train.loop.train`'s recipe as it is; ``betas`` and ``eps``, which the
    YAML does not set, take OpenPI's pi0.5 values (the ones LeRobot's ``PI05Config`` copies).
    """

    steps: int
    batch_size: int
    lr_peak: float
    lr_final: float
    warmup_steps: int
    weight_decay: float
    grad_clip_norm: float | None
    final_step: int | None
    holdout_every: int
    mixed_precision: Literal["auto", "no", "bf16"]
    log_every: int
    ckpt_every: int | None
    device: Literal["cpu", "cuda"]  # accelerate places the model
    seed: int
    event_repeat: int  # each window before a grasp or release this many times per epoch
    betas: tuple[float, float] = (0.9, 0.95)  # AdamW's
    eps: float = 1e-8

    def __post_init__(self) -> None:
        positive("train", self, "steps", "batch_size", "lr_peak")
        positive("train", self, "log_every", "event_repeat", "eps")
        if self.warmup_steps >= self.steps:
            raise ConfigError(
                f"train.warmup_steps ({self.warmup_steps}) must be < train.steps ({self.steps})"
            )
        if self.warmup_steps < 0:
            raise ConfigError(f"train.warmup_steps must be >= 0, got {self.warmup_steps}")
        if not 0 <= self.lr_final <= self.lr_peak:
            raise ConfigError(f"train.lr_final must be in [0, lr_peak], got {self.lr_final!r}")
        if len(self.betas) != 2 or not all(0 <= b < 1 for b in self.betas):
            raise ConfigError(f"train.betas must be two numbers in [0, 1), got {self.betas}")
        if self.grad_clip_norm is not None and not self.grad_clip_norm > 0:
            raise ConfigError(
                f"train.grad_clip_norm must be > 0 or null, got {self.grad_clip_norm}"
            )
        if self.ckpt_every is not None:
            positive("train", self, "ckpt_every")
        if self.final_step is not None and not 0 <= self.final_step < self.steps:
            raise ConfigError(
                f"train.final_step ({self.final_step}) must be in [0, train.steps - 1]"
            )
        if self.holdout_every < 0 or self.holdout_every == 1:
            raise ConfigError(
                f"train.holdout_every must be 0 (none) or >= 2, got {self.holdout_every}"
            )

    @property
    def final_step_index(self) -> int:
        """The 0-based update whose checkpoint is the final one."""
        return self.steps - 1 if self.final_step is None else self.final_step


# the scene-graph executor's variants (Table IV) and, beyond the paper, the full system
# with re-observe and retry (runtime.recovery)
VARIANTS = ("full", "-G", "-R", "-H", "full+recovery")


@dataclass(frozen=True)
class MissionEvalConfig:
    """Cross-site missions (paper, Sec. VII-A/D; Tables I and IV) on the missions stage's scenes.

    Every mission scene runs with the ``full`` system (Table I); the other
    ``variants`` (-G, -R, -H) run on the scenes of ``ablation_families``
    (Table IV), the first ``ablation_per_family`` of each.  ``source``: the
    bundle's policy or the expert oracle for the local skills;
    ``skill_timeout``: simulated s per policy-driven skill.
    """

    enabled: bool
    baseline: bool  # also run the monolithic whole-task policy (Table I's first column)
    baseline_timeout: float  # simulated s of one monolithic mission
    variants: tuple[str, ...]
    ablation_families: tuple[str, ...]
    ablation_per_family: int  # scenes per ablation family (the first of the missions stage's)
    source: Literal["policy", "oracle"]
    method: Literal["mpar", "nominal_time", "rtc_direct"]
    condition: Literal["C0", "C1", "C2", "C3"]
    skill_timeout: float

    def __post_init__(self) -> None:
        positive("eval.missions", self, "skill_timeout", "baseline_timeout", "ablation_per_family")
        known("eval.missions", "variants", self.variants, VARIANTS)
        known("eval.missions", "ablation_families", self.ablation_families, C.MISSIONS)
        if "full" not in self.variants:
            raise ConfigError("eval.missions.variants must include 'full' (Table I runs it)")


@dataclass(frozen=True)
class EvalConfig:
    """Closed-loop evaluation protocol (paper, Sec. VII-C): paired local-skill trials.

    ``trials_per_cell`` scenes per task (seeds ``seed_base ..``, apart from the
    training scenes), each run for every method under every condition with the
    same seed; ``source`` is the bundle's trained ``policy``, the expert
    ``oracle`` or a stock LeRobot checkpoint (``lerobot``: the ``pretrained_model``
    folder ``lerobot_policy`` of lerobot-train, :mod:`pipeline.runtime.serving.lerobot_stock`;
    the missions keep ``missions.source``); ``timeout`` is simulated seconds per trial.
    """

    trials_per_cell: int
    conditions: tuple[str, ...]
    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    source: Literal["policy", "oracle", "lerobot"]
    lerobot_policy: str | None  # read only with source lerobot
    seed_base: int
    timeout: float
    missions: MissionEvalConfig

    def __post_init__(self) -> None:
        positive("eval", self, "trials_per_cell", "timeout")
        known("eval", "conditions", self.conditions, ("C0", "C1", "C2", "C3"))
        known("eval", "tasks", self.tasks, C.SKILLS)
        known("eval", "methods", self.methods, ("rtc_direct", "nominal_time", "mpar"))
        if not self.conditions or not self.tasks or not self.methods:
            raise ConfigError("eval: conditions, tasks and methods must not be empty")
        if self.source == "lerobot" and not self.lerobot_policy:
            raise ConfigError(
                "eval.lerobot_policy: missing (eval.source=lerobot needs the path of a LeRobot "
                "pretrained_model folder, e.g. outputs/act/checkpoints/last/pretrained_model)"
            )


@dataclass(frozen=True)
class MissionConfig:
    """Cross-site mission scenes (paper, Sec. VII-A): ``seeds_per_family`` per family.

    Seeds are the first ``seeds_per_family`` from ``seed_base`` whose mission
    layout joins (:func:`pipeline.scenegraph.mission.mission_scene.mission_seeds`).
    """

    families: tuple[str, ...]
    seeds_per_family: int
    seed_base: int

    def __post_init__(self) -> None:
        positive("mission", self, "seeds_per_family")
        known("mission", "families", self.families, C.MISSIONS)
        if not self.families or len(set(self.families)) != len(self.families):
            raise ConfigError("mission.families must be a non-empty list without repeats")
        if self.seed_base < 0:
            raise ConfigError(f"mission.seed_base must be >= 0, got {self.seed_base}")


@dataclass(frozen=True)
class WholeTaskConfig:
    """The monolithic baseline's demonstrations (paper, Sec. VII-A): complete missions.

    ``seeds_per_family`` mission scenes per family from ``seed_base`` (apart from
    the evaluation's), each executed end to end by the expert through the Scene
    Graph executor and kept when it succeeds; the dataset's ``repo_id``.  The
    policy trains on it with the ``train`` group's recipe, for ``train_steps`` updates
    instead of ``train.steps`` where that is set (a dataset a few per cent of the
    local skills' size reaches the same number of passes in as many per cent of the
    updates).
    """

    families: tuple[str, ...]
    seeds_per_family: int
    seed_base: int
    repo_id: str
    train_steps: int | None  # None: train.steps

    def __post_init__(self) -> None:
        positive("whole_task", self, "seeds_per_family")
        if self.train_steps is not None:
            positive("whole_task", self, "train_steps")
        known("whole_task", "families", self.families, C.MISSIONS)
        if not self.families or self.seed_base < 0 or not self.repo_id:
            raise ConfigError("whole_task: families, seed_base >= 0 and repo_id are required")


@dataclass(frozen=True)
class AggregateConfig:
    """Closed-loop data aggregation (DAgger-style; ``pipeline/aggregate``), ``rounds`` rounds.

    Each round rolls the last policy out on ``episodes_per_skill`` fresh scenes of every
    skill (seeds ``seed_base + (round - 1) * episodes_per_skill ..``, apart from the
    evaluation's) through ``method`` under a condition drawn per rollout from
    ``conditions``, for at most ``timeout`` simulated s; relabels every 0.25 s window
    with the expert, appends the windows to the dataset and retrains the policy from
    scratch with the ``train`` group.  ``replan_check_every``: every n-th rollout also
    measures the relabel against a full replan (0: never).  0 rounds deploys the train
    stage's policy.
    """

    rounds: int
    episodes_per_skill: int
    seed_base: int
    conditions: tuple[str, ...]
    method: Literal["rtc_direct", "nominal_time", "mpar"]
    timeout: float
    replan_check_every: int

    def __post_init__(self) -> None:
        positive("aggregate", self, "episodes_per_skill", "timeout")
        known("aggregate", "conditions", self.conditions, ("C0", "C1", "C2", "C3"))
        if self.rounds < 0 or self.seed_base < 0 or self.replan_check_every < 0:
            raise ConfigError("aggregate: rounds, seed_base and replan_check_every must be >= 0")
        if not self.conditions:
            raise ConfigError("aggregate: conditions must not be empty")

    def seeds(self, round_index: int) -> range:
        """The scene seeds of round ``round_index`` (1-based), the same for every skill."""
        start = self.seed_base + (round_index - 1) * self.episodes_per_skill
        return range(start, start + self.episodes_per_skill)


@dataclass(frozen=True)
class TrackingConfig:
    """MLflow: experiment name, sqlite database and artifact folder under the repository root."""

    enabled: bool
    experiment: str
    db: str
    artifacts: str


@dataclass(frozen=True)
class ExecutorConfig:
    """How per-episode work fans out: serial, a local process pool, or Ray."""

    kind: Literal["serial", "process", "ray"]
    workers: int
    task_timeout_s: float
    ray_address: str | None

    def __post_init__(self) -> None:
        positive("executor", self, "workers", "task_timeout_s")


@dataclass(frozen=True)
class DemoConfig:
    """The foundation demo (scripted grasp and transfer): ``make demo``, outside the DAG."""

    task: str
    seed: int
    cruise_speed: float

    def __post_init__(self) -> None:
        known("demo", "task", (self.task,), C.SKILLS)
        positive("demo", self, "cruise_speed")


@dataclass(frozen=True)
class Config:
    """The whole configuration (``params.yaml`` is this, materialised)."""

    preset: Literal["smoke", "default", "paper"]
    paths: PathsConfig
    robot: RobotConfig
    scene: SceneConfig
    task: TaskConfig
    planner: PlannerConfig
    render: RenderConfig
    dataset: DatasetConfig
    policy: PolicyConfig
    train: TrainConfig
    aggregate: AggregateConfig
    runtime: RuntimeConfig
    mission: MissionConfig
    whole_task: WholeTaskConfig
    eval: EvalConfig
    tracking: TrackingConfig
    executor: ExecutorConfig
    demo: DemoConfig

    def __post_init__(self) -> None:
        check_disjoint(self)  # training and evaluation scenes never share a seed
