"""Training checkpoints: safetensors and JSON only (no pickle), written atomically.

``<run>/checkpoints/<step:06d>/`` (``step`` = the 0-based index of the last update done):

* ``config.json`` + ``model.safetensors``: ``policy.save_pretrained`` (model or adapters);
* ``processor.json``: the :class:`ChunkProcessor` with its normalisation statistics;
* ``optimizer.safetensors`` + ``optimizer.json``: the optimiser's ``state_dict`` with every
  tensor flattened to ``state.<param index>.<name>`` and the rest (param groups, the names
  and shapes of the parameters in optimiser order) as JSON;
* ``trainer_state.json``: step, the next update's lr, scheduler state, sampler state,
  the torch / CUDA / numpy / Python RNG states as lists (one set per process), the train
  settings and the loss history.  The project passes its own generators explicitly; the
  global states are kept because a policy's ``forward`` draws its flow noise from them.

The folder is built as a hidden temporary sibling and renamed into place when complete.
``<run>/checkpoints/final.json`` names the checkpoint of the fixed ``train.final_step``
(:func:`mark_final`).  Every load problem is a :class:`CheckpointError` that names the file.
"""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from pipeline.infra.atomic import replace_dir, temp_sibling, write_json
from pipeline.policy.base import CONFIG_FILE, PROCESSOR_FILE, WEIGHTS_FILE
from pipeline.policy.processor import ChunkProcessor

OPTIM_TENSORS = "optimizer.safetensors"
OPTIM_JSON = "optimizer.json"
TRAINER_STATE = "trainer_state.json"
FINAL_FILE = "final.json"
TRAINING_ONLY_FILES = (OPTIM_TENSORS, OPTIM_JSON, TRAINER_STATE)  # not needed to run the policy
CHECKPOINT_FILES = (
    CONFIG_FILE,
    WEIGHTS_FILE,
    PROCESSOR_FILE,
    OPTIM_TENSORS,
    OPTIM_JSON,
    TRAINER_STATE,
)


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, corrupted, or made for another policy or run."""


def checkpoint_dir(run_dir: str | Path, step: int) -> Path:
    return Path(run_dir) / "checkpoints" / f"{int(step):06d}"


def named_trainable(policy) -> list[tuple[str, torch.nn.Parameter]]:
    """``policy.trainable_parameters()`` with their module names, in that order."""
    names = {id(p): n for n, p in policy.named_parameters()}
    return [
        (names.get(id(p), f"<unnamed {i}>"), p) for i, p in enumerate(policy.trainable_parameters())
    ]


# -- RNG states ---------------------------------------------------------------------------
def module_generators(policy) -> dict[str, torch.Generator]:
    """Every ``torch.Generator`` held as an attribute of the policy or a submodule, by path.

    A policy may draw its training noise from its own generator instead of the global
    RNG (the compact policy does); an exact resume needs those states too.
    """
    out = {}
    for prefix, module in policy.named_modules():
        for name, value in vars(module).items():
            if isinstance(value, torch.Generator):
                out[f"{prefix}.{name}" if prefix else name] = value
    return out


def rng_state(policy=None) -> dict:
    """This process's torch (CPU, current CUDA device), numpy and Python RNG states as lists,
    and those of the policy's own generators (:func:`module_generators`)."""
    np_state = np.random.get_state()  # noqa: NPY002 (the legacy global state, see module doc)
    state = {
        "torch": torch.get_rng_state().tolist(),
        "numpy": [np_state[0], np_state[1].tolist(), *[float(x) for x in np_state[2:]]],
        "python": [random.getstate()[0], list(random.getstate()[1]), random.getstate()[2]],
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state().tolist()
    if policy is not None:
        gens = module_generators(policy)
        state["generators"] = {k: g.get_state().tolist() for k, g in sorted(gens.items())}
    return state


def set_rng_state(state: dict, policy=None) -> None:
    """Restore what :func:`rng_state` captured (the policy's generators when given)."""
    torch.set_rng_state(torch.tensor(state["torch"], dtype=torch.uint8))
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state(  # noqa: NPY002
        (name, np.asarray(keys, dtype=np.uint32), int(pos), int(has_gauss), cached)
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state(torch.tensor(state["cuda"], dtype=torch.uint8))
    if policy is not None:
        gens, saved = module_generators(policy), state.get("generators", {})
        if sorted(gens) != sorted(saved):
            raise CheckpointError(
                f"the policy's generators {sorted(gens)} are not the saved {sorted(saved)}"
            )
        for name, g in gens.items():
            g.set_state(torch.tensor(saved[name], dtype=torch.uint8))


# -- optimiser state <-> safetensors + JSON -------------------------------------------------
def flatten_optimizer(state_dict: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """Split an optimiser ``state_dict`` into flat tensors and a JSON-able rest."""
    tensors, rest = {}, {}
    for pid, entry in state_dict["state"].items():
        rest[str(pid)] = {}
        for name, value in entry.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{pid}.{name}"] = value.detach().cpu().contiguous()
            else:
                rest[str(pid)][name] = value
    groups = [
        {k: list(v) if isinstance(v, tuple) else v for k, v in g.items()}
        for g in state_dict["param_groups"]
    ]
    return tensors, {"state": rest, "param_groups": groups}


def unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    """Inverse of :func:`flatten_optimizer` (tuples such as ``betas`` restored)."""
    state = {int(pid): dict(extra) for pid, extra in meta["state"].items()}
    for key, value in tensors.items():
        _, pid, name = key.split(".", 2)
        state.setdefault(int(pid), {})[name] = value
    groups = [
        {k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["param_groups"]
    ]
    return {"state": state, "param_groups": groups}


# -- save -----------------------------------------------------------------------------------
def save_checkpoint(
    run_dir: str | Path,
    step: int,
    *,
    policy,
    processor: ChunkProcessor,
    optimizer,
    scheduler,
    sampler_state: dict,
    settings: dict,
    history: dict | None = None,
    rng: list[dict] | None = None,
) -> Path:
    """Write ``checkpoints/<step:06d>/`` (module doc) atomically; returns its path.

    ``rng`` is one :func:`rng_state` per process in rank order (default: this process's,
    with the policy's generators).
    """
    final = checkpoint_dir(run_dir, step)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(final)
    tmp.mkdir()
    try:
        policy.save_pretrained(tmp)
        processor.save(tmp)
        tensors, meta = flatten_optimizer(optimizer.state_dict())
        meta["parameters"] = [[n, list(p.shape)] for n, p in named_trainable(policy)]
        save_file(tensors, str(tmp / OPTIM_TENSORS), metadata={"format": "pt"})
        write_json(tmp / OPTIM_JSON, meta)
        sched = scheduler.state_dict()
        sched["lr_lambdas"] = [None] * len(sched.get("lr_lambdas", []))
        write_json(
            tmp / TRAINER_STATE,
            {
                "step": int(step),
                "policy_type": policy.policy_type,
                "next_lr": float(optimizer.param_groups[0]["lr"]),  # update step + 1 runs at it
                "scheduler": sched,
                "sampler": sampler_state,
                "settings": settings,
                "rng": rng if rng is not None else [rng_state(policy)],
                "history": history or {},
            },
        )
        missing = [f for f in CHECKPOINT_FILES if not (tmp / f).is_file()]
        if missing:
            raise CheckpointError(f"policy.save_pretrained did not write {missing}")
        replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def mark_final(run_dir: str | Path, step: int) -> Path:
    """Write ``checkpoints/final.json`` naming the (existing) checkpoint of ``step``."""
    ckpt = checkpoint_dir(run_dir, step)
    if not (ckpt / TRAINER_STATE).is_file():
        raise CheckpointError(f"{ckpt}: no checkpoint to mark final")
    return write_json(ckpt.parent / FINAL_FILE, {"step": int(step), "checkpoint": ckpt.name})


def final_checkpoint(run_dir: str | Path) -> Path:
    """The checkpoint folder ``final.json`` names (the fixed final step)."""
    path = Path(run_dir) / "checkpoints" / FINAL_FILE
    if not path.is_file():
        raise CheckpointError(f"{path} not found: the run has not reached its final step")
    ckpt = path.parent / _read_json(path)["checkpoint"]
    if not ckpt.is_dir():
        raise CheckpointError(f"{path} names {ckpt.name}, which does not exist")
    return ckpt


# -- load -----------------------------------------------------------------------------------
def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise CheckpointError(f"{path} not found: incomplete checkpoint")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupted JSON ({exc})") from None


def _read_tensors(path: Path) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise CheckpointError(f"{path} not found: incomplete checkpoint")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: corrupted safetensors file ({exc})") from None


def read_trainer_state(ckpt: str | Path) -> dict:
    return _read_json(Path(ckpt) / TRAINER_STATE)


def load_policy(ckpt: str | Path, policy_cls, *, device: str = "cpu"):
    """``policy_cls.from_pretrained(ckpt)`` after checking its type and weights file."""
    ckpt = Path(ckpt)
    if not ckpt.is_dir():
        raise CheckpointError(f"{ckpt}: no such checkpoint folder")
    config = _read_json(ckpt / CONFIG_FILE)
    if config.get("policy_type") != policy_cls.policy_type:
        raise CheckpointError(
            f"{ckpt / CONFIG_FILE}: policy_type {config.get('policy_type')!r}, "
            f"but this run trains {policy_cls.policy_type!r}"
        )
    _read_tensors(ckpt / WEIGHTS_FILE)  # a clear error before the policy's own loader
    try:
        return policy_cls.from_pretrained(ckpt, device=device)
    except (SafetensorError, FileNotFoundError, ValueError, KeyError, RuntimeError) as exc:
        raise CheckpointError(
            f"{ckpt}: {policy_cls.__name__}.from_pretrained failed: {exc}"
        ) from exc


def load_processor(ckpt: str | Path) -> ChunkProcessor:
    try:
        return ChunkProcessor.load(ckpt)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{Path(ckpt) / PROCESSOR_FILE}: {exc}") from exc


def load_optimizer_state(ckpt: str | Path, policy, optimizer) -> None:
    """Load the optimiser state, checking it was saved for the same trainable parameters."""
    ckpt = Path(ckpt)
    meta = _read_json(ckpt / OPTIM_JSON)
    tensors = _read_tensors(ckpt / OPTIM_TENSORS)
    mine = [[n, list(p.shape)] for n, p in named_trainable(policy)]
    if meta.get("parameters") != mine:
        raise CheckpointError(
            f"{ckpt / OPTIM_JSON}: saved for other trainable parameters "
            f"({len(meta.get('parameters', []))} saved, {len(mine)} now)"
        )
    optimizer.load_state_dict(unflatten_optimizer(tensors, meta))
