"""Offline action-prediction error on held-out episodes (no simulation).

For every window of the held-out episodes (:func:`pipeline.train.data.split_episodes`)
the policy samples one normalised chunk (flow noise from one seeded ``torch.Generator``,
windows in dataset order, so the numbers are reproducible for a given batch size); the
processor decodes it against the window's measured anchor pose and theta_t into world
targets, and the expert's stored ``target.action_chunk`` is decoded the same way.  Over
the chunk entries that are not padding:

* ``pos_l2_m``: mean Euclidean distance of the base-position targets (m), and per entry
  k in ``pos_l2_m_by_k`` (errors grow along the chunk; None where k is always padding);
* ``yaw_err_rad``: mean absolute wrapped yaw difference;
* ``joint_err_rad``: mean Euclidean norm of the three joint-target differences;
* ``gripper_acc``: share of entries whose close command (g > 0.5) agrees;
* ``chunk_l2``: mean norm of the whole 8-D world-target difference (yaw wrapped; mixes
  metres and radians, the single "mean L2 of the decoded chunk against the expert's");
* ``pos_gain``: median over windows whose expert base moves more than 5 cm from entry 0 to
  the last kept entry of (d_pred . d_exp) / |d_exp|^2, those two displacements: 1 follows
  the expert's pace, below 1 the predicted chunk falls short (``pos_gain_windows`` counted);
* gripper events (:func:`gripper_events`), which ``gripper_acc`` hides because nearly every
  entry holds the previous command: ``grip_event_windows`` (windows whose expert chunk
  closes or releases between two kept entries), ``grip_event_recall`` (share of those whose
  prediction has the same event within one entry of it), ``grip_event_k_err`` (mean entry
  offset of the nearest predicted event of that kind, where there is one) and
  ``grip_event_false`` (share of the windows without an expert event whose prediction has one);
* near the interaction (the windows whose expert chunk has a gripper event), the errors with
  each camera blanked (:func:`occlusion`): ``near_*``, ``blank_base_*``, ``blank_wrist_*``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import torch

from pipeline import constants as C
from pipeline.data.encoding import decode_chunk, wrap_angle
from pipeline.policy.processor import ChunkProcessor
from pipeline.train.data import FEATURES_KEY, IMAGE_KEYS, TrainData, feature_hook
from pipeline.train.loop import prepare_batch


def _policy_device(policy) -> torch.device:
    p = next(iter(policy.parameters()), None)
    return p.device if p is not None else torch.device("cpu")


def predict_world(
    policy,
    processor: ChunkProcessor,
    data: TrainData,
    rows,
    *,
    batch_size: int = 32,
    seed: int = 0,
    num_steps: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted, expert) world targets (N, 10, 8) float64 and the padding mask (N, 10)."""
    device = _policy_device(policy)
    gen = torch.Generator(device=device).manual_seed(int(seed))
    preds, experts, pads = [], [], []
    was_training = policy.training
    policy.eval()
    try:
        with torch.no_grad():
            for i in range(0, len(rows), batch_size):
                raw = data.cache.batch(rows[i : i + batch_size])
                batch = prepare_batch(processor, raw, device)
                batch.pop(C.TARGET_CHUNK, None)  # the policy must not see the answer
                batch.pop(C.TARGET_CHUNK_PAD, None)
                chunk = policy.sample_chunk(batch, generator=gen, num_steps=num_steps)
                anchor = raw[C.ANCHOR_POSE].double().numpy()
                theta = raw[C.OBS_STATE][:, 0:3].double().numpy()
                preds.append(processor.decode(chunk.float(), anchor, theta))
                experts.append(decode_chunk(raw[C.TARGET_CHUNK].double().numpy(), anchor, theta))
                pads.append(raw[C.TARGET_CHUNK_PAD].numpy())
    finally:
        policy.train(was_training)
    return np.concatenate(preds), np.concatenate(experts), np.concatenate(pads)


def chunk_errors(pred: np.ndarray, expert: np.ndarray, pad: np.ndarray) -> dict:
    """The module doc's metrics of decoded world targets (N, K, 8) over ``~pad`` entries."""
    keep = ~np.asarray(pad, dtype=bool)
    if not keep.any():
        raise ValueError("chunk_errors: every entry is padding")
    diff = pred - expert
    diff[..., 7] = wrap_angle(diff[..., 7])
    pos = np.linalg.norm(diff[..., 4:7], axis=-1)
    by_k = [
        float(pos[:, k][keep[:, k]].mean()) if keep[:, k].any() else None
        for k in range(pos.shape[1])
    ]  # None: entry k is padding in every window
    close_pred = pred[..., 3] > C.GRIPPER_CLOSE_THRESHOLD
    close_exp = expert[..., 3] > C.GRIPPER_CLOSE_THRESHOLD
    return {
        "pos_l2_m": float(pos[keep].mean()),
        "pos_l2_m_by_k": by_k,
        "yaw_err_rad": float(np.abs(diff[..., 7])[keep].mean()),
        "joint_err_rad": float(np.linalg.norm(diff[..., 0:3], axis=-1)[keep].mean()),
        "gripper_acc": float((close_pred == close_exp)[keep].mean()),
        "chunk_l2": float(np.linalg.norm(diff, axis=-1)[keep].mean()),
        "n_windows": int(pred.shape[0]),
        "n_entries": int(keep.sum()),
        **position_gain(pred, expert, keep),
        **gripper_events(pred, expert, pad),
    }


def position_gain(
    pred: np.ndarray, expert: np.ndarray, keep: np.ndarray, min_move: float = 0.05
) -> dict:
    """The module doc's ``pos_gain`` (None where no window moves ``min_move`` m)."""
    n = np.arange(len(pred))
    last = keep.shape[1] - 1 - np.argmax(keep[:, ::-1], axis=1)  # last kept entry
    d_e = expert[n, last, 4:7] - expert[:, 0, 4:7]
    d_p = pred[n, last, 4:7] - pred[:, 0, 4:7]
    norm2 = np.einsum("ij,ij->i", d_e, d_e)
    moving = keep[:, 0] & (norm2 > min_move**2)
    gain = np.einsum("ij,ij->i", d_p, d_e)[moving] / norm2[moving]
    return {
        "pos_gain": float(np.median(gain)) if gain.size else None,
        "pos_gain_windows": int(gain.size),
    }


def gripper_events(pred: np.ndarray, expert: np.ndarray, pad: np.ndarray, tol: int = 1) -> dict:
    """The module doc's gripper-event figures of decoded targets (N, K, 8); None if undefined.

    An event at entry k >= 1 is a change of the close command (g > 0.5) from entry k - 1 to
    k, both kept; one between the observation and entry 0 is not seen.  A window's expert
    event is its first one; the prediction matches it with an event of the same direction
    (close or release) at most ``tol`` entries away.
    """
    both = ~np.asarray(pad, dtype=bool)
    both = both[:, 1:] & both[:, :-1]
    close_p = pred[..., 3] > C.GRIPPER_CLOSE_THRESHOLD
    close_e = expert[..., 3] > C.GRIPPER_CLOSE_THRESHOLD
    ev_p = (close_p[:, 1:] != close_p[:, :-1]) & both
    ev_e = (close_e[:, 1:] != close_e[:, :-1]) & both
    windows = np.flatnonzero(ev_e.any(axis=1))
    hits, offsets = 0, []
    for n in windows:
        k = int(np.argmax(ev_e[n]))
        same = np.flatnonzero(ev_p[n] & (close_p[n, 1:] == close_e[n, k + 1]))
        if same.size:
            offsets.append(int(np.abs(same - k).min()))
            hits += offsets[-1] <= tol
    quiet = both.any(axis=1) & ~ev_e.any(axis=1)
    return {
        "grip_event_windows": int(windows.size),
        "grip_event_recall": hits / windows.size if windows.size else None,
        "grip_event_k_err": float(np.mean(offsets)) if offsets else None,
        "grip_event_false": float((ev_p.any(axis=1) & quiet).sum() / quiet.sum())
        if quiet.any()
        else None,
    }


def offline_eval(
    policy,
    processor: ChunkProcessor,
    data: TrainData,
    *,
    episodes=None,
    batch_size: int = 32,
    seed: int = 0,
    num_steps: int | None = None,
) -> dict:
    """The module doc's errors over ``episodes`` (default: the held-out ones)."""
    episodes = data.split.held_out if episodes is None else tuple(episodes)
    if not episodes:
        raise ValueError("offline_eval: no held-out episodes (train.holdout_every = 0?)")
    rows = data.cache.rows_of(episodes)
    data.cache.attach_features(policy)  # frozen features, if the policy has the hook
    pred, expert, pad = predict_world(
        policy, processor, data, rows, batch_size=batch_size, seed=seed, num_steps=num_steps
    )
    out = chunk_errors(pred, expert, pad)
    out["episodes"] = [int(e) for e in episodes]
    near = rows[_event_windows(expert, pad)]
    if near.size:
        out.update(
            occlusion(
                policy, processor, data, near, batch_size=batch_size, seed=seed, num_steps=num_steps
            )
        )
    return out


def _event_windows(expert: np.ndarray, pad: np.ndarray) -> np.ndarray:
    """Indices of the windows whose expert chunk closes or releases the gripper."""
    keep = ~np.asarray(pad, dtype=bool)
    closed = expert[..., 3] > C.GRIPPER_CLOSE_THRESHOLD
    change = (closed[:, 1:] != closed[:, :-1]) & keep[:, 1:] & keep[:, :-1]
    return np.flatnonzero(change.any(axis=1))


class _Blanked:
    """A frame cache whose camera ``camera`` (0 base, 1 wrist) shows a black frame.

    Images are zeroed; frozen features are recomputed by the policy's hook from the
    blanked images when the cache holds them, or else (a feature store) that camera's
    features are replaced by the black frame's (``blank``: the hook's (1, 2, ...) output
    on two black frames, for features laid out per camera as the compact policy's are).
    """

    def __init__(self, cache, camera: int, hook, blank) -> None:
        self.cache, self.camera, self.hook, self.blank = cache, camera, hook, blank

    def batch(self, rows) -> dict:
        out = self.cache.batch(rows)
        if FEATURES_KEY not in out:
            key = IMAGE_KEYS[self.camera]
            out[key] = torch.zeros_like(out[key])
            return out
        if self.cache.images:
            idx = torch.as_tensor(np.asarray(rows, dtype=np.int64))
            imgs = [self.cache.images[k].index_select(0, idx).float() / 255.0 for k in IMAGE_KEYS]
            imgs[self.camera] = torch.zeros_like(imgs[self.camera])
            out[FEATURES_KEY] = self.hook(*imgs).detach().float().cpu()
        elif self.blank is not None:
            out[FEATURES_KEY] = out[FEATURES_KEY].clone()
            out[FEATURES_KEY][:, self.camera] = self.blank[0, self.camera]
        else:
            raise ValueError("cannot blank one camera in features not laid out per camera")
        return out


def occlusion(policy, processor, data: TrainData, rows, **kwargs) -> dict:
    """Near the interaction, which camera the policy relies on: errors with one blanked.

    Over ``rows`` (the held-out windows whose expert chunk has a gripper event, where the
    grasp or release is decided), the chunk errors as they are (``near_*``) and with the
    base or the wrist camera showing a black frame (``blank_base_*``, ``blank_wrist_*``):
    the base-position error, the joint error and the gripper-event recall.
    """
    hook, blank = feature_hook(policy), None
    if hook is not None:
        h, w = data.cache.image_size
        black = torch.zeros(1, 3, h, w, device=_policy_device(policy))
        with torch.no_grad():
            feats = hook(black, black).detach().float().cpu()
        blank = feats if feats.ndim >= 2 and feats.shape[1] == 2 else None
    keys = ("pos_l2_m", "joint_err_rad", "grip_event_recall")
    out = {}
    views = (
        ("near", data.cache),
        ("blank_base", _Blanked(data.cache, 0, hook, blank)),
        ("blank_wrist", _Blanked(data.cache, 1, hook, blank)),
    )
    with torch.no_grad():
        for name, cache in views:
            view = SimpleNamespace(cache=cache)
            errs = chunk_errors(*predict_world(policy, processor, view, rows, **kwargs))
            out.update({f"{name}_{k}": errs[k] for k in keys})
    out["near_windows"] = len(rows)
    return out
