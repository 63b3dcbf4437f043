"""Training data: the export stage's LeRobot dataset, split by episode, cached, sampled.

* Loading goes through LeRobot (``LeRobotDataset`` with the PyAV backend, no
  ``delta_timestamps``: the chunk is the per-frame feature ``target.action_chunk``).
* :func:`split_episodes`: episode ``e`` is held out iff ``e % k == k - 1``
  (``k = train.holdout_every``; 0 holds none out), so evaluation never sees a training
  episode.  The export orders episodes round-robin over the skills, so a ``k`` coprime
  with the number of skills (7 with the six skills) holds out every skill alike.  In an
  aggregated dataset (a per-frame ``source``) only the expert episodes are candidates,
  ranked in dataset order, so its held-out set is the expert dataset's own and the
  offline figures of every round compare with the train stage's; every aggregated
  episode trains.
* :class:`FrameCache`: every frame decoded once (one pass per episode and camera through
  LeRobot's ``decode_video_frames``, :func:`pipeline.data.lerobot_read.episode_frames`)
  into uint8 tensors in memory, or, for a frozen-vision policy with a feature store
  (:mod:`pipeline.train.features`, the ``features`` stage), no frame at all: batches come
  from it.
  Memory is ``frames x 2 x H x W x 3`` bytes: about 39,000 x 2 x 128 x 128 x 3 = 3.8 GB
  for the default preset, 39,200 x 2 x 224 x 224 x 3 = 11.8 GB for the paper's (plus
  the frozen features when cached: 6.4 GB more for the default's 4 x 4 grids).
  Images are served as float32 ``uint8 / 255``, bit for bit what ``LeRobotDataset``
  returns.
* Frozen-feature hook (:func:`feature_hook`): a policy with
  ``precompute_features(images_base, images_wrist)`` (both (B, 3, H, W) float32 in
  [0, 1], on the policy's device, called under ``torch.no_grad``) returning a (B, ...)
  tensor gets that tensor, computed once per frame by :meth:`FrameCache.attach_features`
  and kept on the CPU in float32, under :data:`FEATURES_KEY` in every batch *instead of*
  the two images.  The policy's ``forward`` and ``sample_chunk`` must then accept a batch
  without the image keys.  The compact policy's form, ``vision_features(batch)`` with
  ``config.freeze_vision`` true, is taken as the same hook.
* :class:`BatchSampler`: seeded epoch permutations (``torch.Generator``); its state is
  (epoch, position), stored in the checkpoint, so batch order resumes exactly.
  :meth:`TrainData.sampler` can put the windows before a grasp or release into each epoch
  ``event_repeat`` times (``train.event_repeat``): the final approach is a small share of
  each demonstration and of the loss, and where the learned policy stops short.

A raw batch holds OBS_IMAGE_BASE/OBS_IMAGE_WRIST (B, 3, H, W) float32 (or FEATURES_KEY),
OBS_STATE (B, 8), TARGET_CHUNK (B, 10, 8), TARGET_CHUNK_PAD (B, 10) bool, ANCHOR_POSE
(B, 4), "task" list[str], "episode_index" and "index" (the dataset row) (B,) int64; the
policy's processor normalises it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline import constants as C
from pipeline.data.lerobot_read import (
    IMAGE_KEYS,
    chunk_of,
    dataset_columns,
    episode_frames,
    load_dataset,
    task_names,
)
from pipeline.train.features import check_fingerprint, open_store

FEATURES_KEY = "features.vision"
_ARRAY_KEYS = (C.OBS_STATE, C.TARGET_CHUNK, C.TARGET_CHUNK_PAD, C.ANCHOR_POSE)
_GRIPPER = C.ACTION_NAMES.index("gripper")  # the chunk's close command (absolute in both forms)


@dataclass(frozen=True)
class EpisodeSplit:
    """Episode indices used for training and held out for offline evaluation."""

    train: tuple[int, ...]
    held_out: tuple[int, ...]


def split_episodes(n_episodes: int, holdout_every: int, candidates=None) -> EpisodeSplit:
    """The ``i``-th of the ``candidates`` (default: every episode) is held out iff
    ``i % k == k - 1`` (module doc); k = 0 holds none out."""
    if holdout_every < 0 or holdout_every == 1:
        raise ValueError(f"holdout_every must be 0 or >= 2, got {holdout_every}")
    eps = range(n_episodes)
    k = holdout_every
    pool = eps if candidates is None else sorted(int(e) for e in candidates)
    if any(not 0 <= e < n_episodes for e in pool):
        raise ValueError(f"holdout candidates outside the {n_episodes} episodes")
    held = tuple(e for i, e in enumerate(pool) if k and i % k == k - 1)
    train = tuple(e for e in eps if e not in set(held))
    if not train:
        raise ValueError(f"no training episode among {n_episodes} with holdout_every={k}")
    return EpisodeSplit(train, held)


def feature_hook(policy):
    """``(images_base, images_wrist) -> features`` of a policy with frozen vision, or None."""
    fn = getattr(policy, "precompute_features", None)
    if callable(fn):
        return fn
    vf = getattr(policy, "vision_features", None)
    if callable(vf) and getattr(getattr(policy, "config", None), "freeze_vision", False) is True:
        return lambda base, wrist: vf({C.OBS_IMAGE_BASE: base, C.OBS_IMAGE_WRIST: wrist})
    return None


class FrameCache:
    """A dataset's per-frame arrays, and its frames in memory or their features on disk.

    ``images`` is empty when the frames were not decoded (``from_dataset(images=False)``):
    then a :class:`~pipeline.train.features.FeatureStore` (``store``) must serve the
    policy's frozen features, and ``image_size`` is the dataset's declared one.
    """

    def __init__(
        self,
        images: dict,
        arrays: dict,
        tasks: list[str],
        episode: torch.Tensor,
        image_size: tuple[int, int] | None = None,
    ):
        self.images = images  # key -> (N, 3, H, W) uint8
        self.arrays = arrays  # key -> (N, ...) tensor
        self.tasks = tasks  # per frame
        self.episode = episode  # (N,) int64
        self.source = None  # (N,) int64 per-frame source of an aggregated dataset, else None
        self.store = None  # a FeatureStore of this dataset's rows (TrainData.load sets it)
        self.features = None  # a (N, ...) tensor, or the store, once attached
        if image_size is None:
            image_size = tuple(images[C.OBS_IMAGE_BASE].shape[-2:])
        self._image_size = tuple(int(v) for v in image_size)

    @classmethod
    def from_dataset(cls, ds, *, images: bool = True) -> FrameCache:
        """Decode a ``LeRobotDataset`` once: one PyAV pass per episode and camera.

        With ``images=False`` only the per-frame arrays are read (a policy that trains
        on a :class:`~pipeline.train.features.FeatureStore` never needs a frame).
        """
        cols, episode = dataset_columns(ds)
        episode = torch.as_tensor(episode)
        arrays = {k: torch.as_tensor(np.asarray(cols[k])) for k in _ARRAY_KEYS}
        arrays[C.TARGET_CHUNK] = chunk_of(arrays[C.TARGET_CHUNK])  # stored flat
        names = task_names(ds)
        tasks = [names[int(i)] for i in cols["task_index"]]
        decoded = {}
        if images:
            parts = list(episode_frames(ds, cols, episode))
            for j, key in enumerate(IMAGE_KEYS):
                decoded[key] = torch.cat([p[j] for p in parts]).contiguous()
        size = tuple(ds.meta.features[C.OBS_IMAGE_BASE]["shape"][:2])  # (H, W, 3)
        cache = cls(decoded, arrays, tasks, episode, image_size=size)
        if C.SOURCE in cols:
            cache.source = torch.as_tensor(np.asarray(cols[C.SOURCE], dtype=np.int64).reshape(-1))
        return cache

    def expert_episodes(self) -> list[int] | None:
        """Episodes whose frames are all expert (source 0); None without a source column."""
        if self.source is None:
            return None
        eps = self.episode.numpy()
        aggregated = set(np.unique(eps[self.source.numpy() != 0]).tolist())
        return [e for e in np.unique(eps).tolist() if e not in aggregated]

    def __len__(self) -> int:
        return len(self.tasks)

    @property
    def image_size(self) -> tuple[int, int]:
        return self._image_size

    @property
    def nbytes(self) -> int:
        """Bytes held in memory: images (uint8), arrays and in-memory features (not a store)."""
        tensors = [*self.images.values(), *self.arrays.values()]
        if isinstance(self.features, torch.Tensor):
            tensors.append(self.features)
        return sum(t.element_size() * t.nelement() for t in tensors)

    def rows_of(self, episodes) -> np.ndarray:
        """Frame rows of the given episodes, in dataset order."""
        return np.flatnonzero(np.isin(self.episode.numpy(), np.asarray(list(episodes))))

    def attach_features(self, policy, batch_size: int = 64) -> bool:
        """Cache the policy's frozen features per frame (module doc); False if it has no hook.

        Replaces any features cached for another policy (and drops them for a policy
        without the hook), so batches always match the policy being trained or evaluated.
        """
        fn = feature_hook(policy)
        self.features = None
        if fn is None:
            if not self.images:
                raise ValueError(
                    f"{type(policy).__name__} has no frozen vision: it trains on the images, "
                    "which this cache did not decode (load it with images)"
                )
            return False
        if self.store is not None:
            check_fingerprint(self.store, policy)
            self.features = self.store
            return True
        if not self.images:
            raise ValueError("no feature store and no decoded images: nothing to compute from")
        device = next(iter(policy.parameters())).device
        out = []
        with torch.no_grad():
            for i in range(0, len(self), batch_size):
                base, wrist = (self.images[k][i : i + batch_size].to(device) for k in IMAGE_KEYS)
                feats = fn(base.float() / 255.0, wrist.float() / 255.0)
                out.append(feats.detach().float().cpu())
        self.features = torch.cat(out)
        if self.features.shape[0] != len(self):
            raise ValueError(
                f"precompute_features gave {self.features.shape[0]} rows, not {len(self)}"
            )
        return True

    def batch(self, rows) -> dict:
        """The raw batch (module doc) of the given frame rows."""
        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64))
        out = {k: v.index_select(0, idx) for k, v in self.arrays.items()}  # (20x [idx] speed)
        if isinstance(self.features, torch.Tensor):
            out[FEATURES_KEY] = self.features.index_select(0, idx)
        elif self.features is not None:  # the store on disk
            out[FEATURES_KEY] = self.features.rows(idx.numpy())
        else:
            for k in IMAGE_KEYS:
                out[k] = self.images[k].index_select(0, idx).float().div_(255.0)
        out["task"] = [self.tasks[i] for i in idx.tolist()]
        out["episode_index"] = self.episode[idx]
        out["index"] = idx  # the frame's row in the dataset (LeRobot's "index")
        return out


class BatchSampler:
    """Seeded batches of rows: epoch ``e`` is a permutation drawn from ``(seed, e)``.

    A batch that runs past the end of an epoch continues into the next one, so every
    batch is full and every row is seen once per epoch.  :meth:`state_dict` is
    ``{"epoch", "position"}`` (plus the checks below): all it takes to resume.
    """

    def __init__(self, rows, batch_size: int, seed: int):
        self.rows = np.asarray(rows, dtype=np.int64)
        if len(self.rows) == 0:
            raise ValueError("BatchSampler: no rows")
        self.batch_size, self.seed = int(batch_size), int(seed)
        self.epoch, self.position = 0, 0
        self._perm = self._permutation(0)

    def _permutation(self, epoch: int) -> np.ndarray:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
        return self.rows[torch.randperm(len(self.rows), generator=g).numpy()]

    def next_batch(self) -> np.ndarray:
        out = []
        while len(out) < self.batch_size:
            take = min(self.batch_size - len(out), len(self._perm) - self.position)
            out.extend(self._perm[self.position : self.position + take].tolist())
            self.position += take
            if self.position == len(self._perm):
                self.epoch, self.position = self.epoch + 1, 0
                self._perm = self._permutation(self.epoch)
        return np.asarray(out, dtype=np.int64)

    def state_dict(self) -> dict:
        return {
            "epoch": self.epoch,
            "position": self.position,
            "seed": self.seed,
            "batch_size": self.batch_size,
            "n_rows": len(self.rows),
        }

    def load_state_dict(self, state: dict) -> None:
        for key, mine in (
            ("seed", self.seed),
            ("batch_size", self.batch_size),
            ("n_rows", len(self.rows)),
        ):
            if state.get(key) != mine:
                raise ValueError(f"sampler state has {key}={state.get(key)!r}, this run {mine!r}")
        self.epoch, self.position = int(state["epoch"]), int(state["position"])
        self._perm = self._permutation(self.epoch)


@dataclass
class TrainData:
    """A cached dataset and its episode split: what the loop and offline evaluation read."""

    cache: FrameCache
    split: EpisodeSplit
    root: Path | None = None

    @classmethod
    def load(
        cls,
        root: str | Path,
        repo_id: str,
        *,
        holdout_every: int,
        features: str | Path | list | None = None,
    ) -> TrainData:
        """Open the dataset at ``root`` with LeRobot and split its episodes.

        With ``features`` (a :mod:`~pipeline.train.features` store of this dataset made
        for a frozen-vision policy, or a chain of them) no frame is decoded: batches carry
        the stored features.  Otherwise (no store, or one that says the policy is not frozen) every
        frame is decoded into memory once.
        """
        ds = load_dataset(root, repo_id)
        store = open_store(features, root) if features is not None else None
        cache = FrameCache.from_dataset(ds, images=store is None)
        cache.store = store
        if store is not None and len(store) != len(cache):
            raise ValueError(f"{features}: {len(store)} feature rows, {root} has {len(cache)}")
        split = split_episodes(int(ds.meta.total_episodes), holdout_every, cache.expert_episodes())
        return cls(cache, split, Path(root))

    @property
    def train_rows(self) -> np.ndarray:
        return self.cache.rows_of(self.split.train)

    @property
    def held_out_rows(self) -> np.ndarray:
        return self.cache.rows_of(self.split.held_out)

    def check_processor(self, processor) -> None:
        """Refuse a processor (hence a policy) made for another image size."""
        if tuple(processor.image_size) != self.cache.image_size:
            raise ValueError(
                f"dataset {self.root or ''} has {self.cache.image_size} (H, W) images, the "
                f"policy's processor expects {tuple(processor.image_size)}"
            )

    def event_rows(self, rows) -> np.ndarray:
        """Those of ``rows`` whose target chunk closes or releases the gripper between two
        kept entries: the last 2.5 s before a grasp or a release."""
        rows = np.asarray(rows, dtype=np.int64)
        idx = torch.as_tensor(rows)
        grip = self.cache.arrays[C.TARGET_CHUNK].index_select(0, idx)[..., _GRIPPER]
        keep = ~self.cache.arrays[C.TARGET_CHUNK_PAD].index_select(0, idx).bool()
        closed = (grip > C.GRIPPER_CLOSE_THRESHOLD).numpy()
        keep = keep.numpy()
        change = (closed[:, 1:] != closed[:, :-1]) & keep[:, 1:] & keep[:, :-1]
        return rows[change.any(axis=1)]

    def sampler(self, batch_size: int, seed: int, event_repeat: int = 1) -> BatchSampler:
        """Batches of the training rows, each :meth:`event_rows` one ``event_repeat`` times
        per epoch (1: every row once)."""
        if not isinstance(event_repeat, int) or event_repeat < 1:
            raise ValueError(f"event_repeat must be an int >= 1, got {event_repeat!r}")
        rows = self.train_rows
        if event_repeat > 1:
            extra = np.repeat(self.event_rows(rows), event_repeat - 1)
            rows = np.concatenate([rows, extra])
        return BatchSampler(rows, batch_size, seed)
