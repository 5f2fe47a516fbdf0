"""Checkpoints that load without unpickling arbitrary objects.

A checkpoint is a directory:

- ``model.pt``: a flat ``dict[str, Tensor]`` (``torch.save(state_dict)``), loaded with
  ``torch.load(..., weights_only=True)``. Everything a policy needs to act, plus the critics and
  target networks for MADDPG (all plain tensors).
- ``training.pt`` (optional, only for ``--resume``): optimizer ``state_dict()``s and random-generator
  states, also loaded with ``weights_only=True`` (nested dicts/lists of tensors and numbers only).
- ``replay.pt`` (optional, MADDPG with ``save_replay: true``): the replay buffer's tensors.
- ``meta.json``: method, world config (``WorldConfig.to_dict()``), algorithm config, observation/action
  dims, library versions, train command, seed, wall time, steps, and the SHA-256 of every file above
  (``files``). ``meta.json`` is covered too: ``meta_sha256`` is the SHA-256 of its own canonical JSON
  (sorted keys, no whitespace) without that key, so an edited entry (say ``algo.goal_order``) is detected
  like a flipped byte in ``model.pt``. Format 1 files (written before ``meta_sha256`` existed) still load,
  with a warning.

Writes are atomic per file (a temporary file in the same directory, ``fsync``, then ``os.replace``) and
``meta.json`` is written last: a reader never sees a half-written file, and a crash between two files
leaves hashes that do not match, which ``load_checkpoint`` reports as a corrupt checkpoint instead of
loading mixed states. Ctrl-C or SIGTERM during a save (writing a 1 GB replay buffer takes seconds) is
held until the save is done, so an impatient second Ctrl-C cannot leave such a mixed checkpoint.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import signal
import tempfile
import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import torch

FORMAT_VERSION = 2  # 2: meta.json carries meta_sha256; 1: it does not (still readable)
READABLE_FORMATS: tuple[int, ...] = (1, 2)
META_HASH = "meta_sha256"
MODEL_FILE = "model.pt"
TRAINING_FILE = "training.pt"
REPLAY_FILE = "replay.pt"
META_FILE = "meta.json"
# World fields that fix the network shapes: a mismatch is an error, any other difference a warning.
STRUCTURAL_FIELDS: tuple[str, ...] = ("robots", "obstacles", "dynamics")
# Fields that legitimately differ between training and inference.
EXPECTED_DIFFERENCES: tuple[str, ...] = ("safety", "reward")


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or does not fit the world it is loaded for."""


@dataclass
class Checkpoint:
    """What ``load_checkpoint`` returns: the model tensors, the metadata and (optionally) training state."""

    path: Path
    model: dict[str, torch.Tensor]
    meta: dict[str, Any]
    training: dict[str, Any] | None = None
    replay: dict[str, torch.Tensor] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def versions() -> dict[str, str]:
    """Versions of the libraries a checkpoint depends on, and the CPU model that trained it."""
    import numpy

    out = {"python": platform.python_version(), "torch": torch.__version__, "numpy": numpy.__version__,
           "cpu": cpu_model()}
    try:
        import stable_baselines3

        out["stable_baselines3"] = stable_baselines3.__version__
    except ImportError:  # pragma: no cover - SB3 is a dependency, but MADDPG does not need it
        pass
    return out


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), or ``"unknown"`` where the system does not say."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, str]:
    """The machine a result was measured on: CPU model, logical cores, Python and the numeric libraries."""
    from importlib import metadata

    info = {"cpu": cpu_model(), "cores": str(os.cpu_count()), "python": platform.python_version()}
    for package in ("torch", "numba", "stable-baselines3", "numpy"):
        try:
            info[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            info[package] = "not installed"
    return info


# --- atomic writes ---------------------------------------------------------------------------------
def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: temp file in the same directory, fsync, ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, path)
    except BaseException:
        try:
            os.unlink(temp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def _tensor_bytes(obj: Any) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def meta_digest(meta: Mapping[str, Any]) -> str:
    """SHA-256 of ``meta``'s canonical JSON (sorted keys, no whitespace), ``meta_sha256`` left out."""
    body = {k: v for k, v in meta.items() if k != META_HASH}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return _sha256(text.encode("utf-8"))


def _with_digest(meta: Mapping[str, Any]) -> str:
    """The ``meta.json`` text of ``meta`` (already JSON-safe) with its ``meta_sha256``."""
    parsed = json.loads(json.dumps(meta, sort_keys=True, allow_nan=False))  # hash exactly what a reader parses
    parsed[META_HASH] = meta_digest(parsed)
    return json.dumps(parsed, indent=2, sort_keys=True, allow_nan=False) + "\n"


# --- save ------------------------------------------------------------------------------------------
def save_checkpoint(directory: str | Path, model: Mapping[str, torch.Tensor], meta: Mapping[str, Any],
                    training: Mapping[str, Any] | None = None,
                    replay: Mapping[str, torch.Tensor] | None = None) -> Path:
    """Write a checkpoint directory (see the module docstring); returns its path.

    ``model`` must be a flat mapping of names to tensors. ``meta`` must be JSON-serialisable; the
    format version, library versions and file hashes are added here.
    """
    directory = Path(directory)
    flat = {}
    for name, value in model.items():
        if not isinstance(value, torch.Tensor):
            raise TypeError(f"model[{name!r}]: expected a tensor, got {type(value).__name__}")
        flat[str(name)] = value.detach().cpu().clone()
    files = {MODEL_FILE: _tensor_bytes(flat)}
    if training is not None:
        files[TRAINING_FILE] = _tensor_bytes(dict(training))
    if replay is not None:
        files[REPLAY_FILE] = _tensor_bytes({k: v.detach().cpu() for k, v in replay.items()})
    full_meta = {"format": FORMAT_VERSION, **dict(meta), "versions": versions(),
                 "files": {name: _sha256(data) for name, data in files.items()}}
    meta_text = _with_digest(json.loads(json.dumps(json_safe(full_meta), default=_json_default, allow_nan=False)))
    with interrupts_held():
        for name, data in files.items():
            atomic_write_bytes(directory / name, data)
        for stale in (TRAINING_FILE, REPLAY_FILE):  # an older checkpoint's optional files no longer apply
            if stale not in files and (directory / stale).exists():
                (directory / stale).unlink()
        atomic_write_text(directory / META_FILE, meta_text)
    return directory


@contextmanager
def interrupts_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block is done, then raise ``KeyboardInterrupt`` once if any came.

    Only the main thread can install handlers; elsewhere (a Ray worker thread) the block runs unguarded.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    numbers = (signal.SIGINT, signal.SIGTERM)
    previous = {number: signal.signal(number, lambda signum, frame: received.append(signum)) for number in numbers}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if received:
        raise KeyboardInterrupt(f"signal {received[0]} during a checkpoint save (held until it was written)")


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced by ``None`` (strict JSON has no NaN/inf)."""
    import math

    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"meta: {type(value).__name__} is not JSON-serialisable")


# --- load ------------------------------------------------------------------------------------------
def resolve_checkpoint(path: str | Path) -> Path:
    """The checkpoint directory at ``path``: itself, or its ``best/`` or ``latest/`` (a run folder)."""
    path = Path(path)
    for candidate in (path, path / "best", path / "latest"):
        if (candidate / META_FILE).is_file():
            return candidate
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path}: no such directory")
    raise CheckpointError(f"checkpoint {path}: no {META_FILE} here nor in best/ or latest/ "
                          "(not a checkpoint or a run folder, or the write was interrupted)")


def read_meta(path: str | Path) -> dict[str, Any]:
    """``meta.json`` of the checkpoint at ``path`` (after ``resolve_checkpoint``)."""
    directory = resolve_checkpoint(path)
    try:
        meta = json.loads((directory / META_FILE).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"checkpoint {directory}: {META_FILE} is corrupt ({error})") from None
    if not isinstance(meta, dict) or "files" not in meta or "method" not in meta:
        raise CheckpointError(f"checkpoint {directory}: {META_FILE} lacks 'method'/'files' (corrupt or not a checkpoint)")
    if meta.get("format") not in READABLE_FORMATS:
        raise CheckpointError(f"checkpoint {directory}: format {meta.get('format')!r}, this code reads "
                              f"{list(READABLE_FORMATS)}")
    if meta["format"] >= 2:
        if meta.get(META_HASH) != meta_digest(meta):
            raise CheckpointError(f"checkpoint {directory}: {META_FILE} was edited or is corrupt (its SHA-256 does not "
                                  f"match {META_HASH})")
    else:
        warnings.warn(f"checkpoint {directory}: {META_FILE} is format 1, not covered by a hash", stacklevel=2)
    return meta


def _load_file(directory: Path, name: str, meta: Mapping[str, Any]) -> Any:
    path = directory / name
    try:
        data = path.read_bytes()
    except OSError as error:
        raise CheckpointError(f"checkpoint {directory}: cannot read {name} ({error})") from None
    expected = meta["files"].get(name)
    if expected is not None and _sha256(data) != expected:
        raise CheckpointError(f"checkpoint {directory}: {name} is corrupt or from another save "
                              "(SHA-256 does not match meta.json)")
    try:
        return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several types for bad archives
        raise CheckpointError(f"checkpoint {directory}: {name} cannot be loaded ({type(error).__name__}: {error})") from None


def load_checkpoint(path: str | Path, method: str | None = None, world_config: Any = None,
                    obs_dim: int | None = None, action_dim: int | None = None,
                    training: bool = False, replay: bool = False) -> Checkpoint:
    """Load and validate a checkpoint (``path``: a checkpoint directory or a run folder).

    Checks the file hashes, that ``method`` matches, and, given a ``WorldConfig``, that robots,
    obstacles and dynamics match it (``CheckpointError`` otherwise; other world differences only warn),
    as well as ``obs_dim`` / ``action_dim`` if given. ``training``/``replay`` also load those files.
    """
    directory = resolve_checkpoint(path)
    meta = read_meta(directory)
    if method is not None and meta["method"] != method:
        raise CheckpointError(f"checkpoint {directory}: trained with method {meta['method']!r}, not {method!r}")
    if MODEL_FILE not in meta["files"]:
        raise CheckpointError(f"checkpoint {directory}: meta.json lists no {MODEL_FILE}")
    if world_config is not None:
        check_world(meta, world_config, directory)
    for name, value in (("obs_dim", obs_dim), ("action_dim", action_dim)):
        if value is not None and meta.get(name) != value:
            raise CheckpointError(f"checkpoint {directory}: {name}={meta.get(name)} but the world has {name}={value}")
    model = _load_file(directory, MODEL_FILE, meta)
    if not isinstance(model, dict) or not all(isinstance(v, torch.Tensor) for v in model.values()):
        raise CheckpointError(f"checkpoint {directory}: {MODEL_FILE} is not a dict of tensors")
    result = Checkpoint(directory, model, meta)
    if training:
        if TRAINING_FILE not in meta["files"]:
            raise CheckpointError(f"checkpoint {directory}: has no {TRAINING_FILE} (an inference-only checkpoint cannot be resumed)")
        result.training = _load_file(directory, TRAINING_FILE, meta)
    if replay and REPLAY_FILE in meta["files"]:
        result.replay = _load_file(directory, REPLAY_FILE, meta)
    return result


AVERAGED_KEY = "averaged_from"  # meta.json of an averaged checkpoint: the checkpoints it averages


def average_checkpoints(sources: Sequence[str | Path], target: str | Path) -> Path:
    """Write the checkpoint whose tensors are the element-wise mean of ``sources``' (two or more of one run;
    stochastic weight averaging over its late trajectory) to ``target``; returns ``target``.

    Every source must hold the same method, world and tensor names, shapes and dtypes (``CheckpointError``
    otherwise). Floating tensors are averaged in float64 and cast back; any other tensor must be equal in all
    sources. The meta is the source with the most transitions' (``steps``) without its validation, and
    there is no optimizer state (an averaged checkpoint acts and is evaluated; it is not resumed); it adds
    ``averaged_from``: the sources' directories and ``steps``, in the order given.
    """
    if len(sources) < 2:
        raise ValueError(f"averaging needs at least two checkpoints, got {len(sources)}")
    loaded = [load_checkpoint(source) for source in sources]
    first = loaded[0]
    for other in loaded[1:]:
        for key in ("method", "world"):
            if other.meta.get(key) != first.meta.get(key):
                raise CheckpointError(f"checkpoints {first.path} and {other.path}: different {key} "
                                      f"({first.meta.get(key)!r} vs {other.meta.get(key)!r}); only one run's "
                                      "checkpoints can be averaged")
        if set(other.model) != set(first.model):
            raise CheckpointError(f"checkpoints {first.path} and {other.path}: different tensor names")
        for name, tensor in first.model.items():
            if other.model[name].shape != tensor.shape or other.model[name].dtype != tensor.dtype:
                raise CheckpointError(f"checkpoints {first.path} and {other.path}: tensor {name} is "
                                      f"{tuple(tensor.shape)} {tensor.dtype} vs {tuple(other.model[name].shape)} "
                                      f"{other.model[name].dtype}")
    averaged: dict[str, torch.Tensor] = {}
    for name, tensor in first.model.items():
        if tensor.is_floating_point():
            averaged[name] = torch.stack([c.model[name].double() for c in loaded]).mean(dim=0).to(tensor.dtype)
        elif all(torch.equal(checkpoint.model[name], tensor) for checkpoint in loaded):
            averaged[name] = tensor
        else:
            raise CheckpointError(f"checkpoints {first.path} and others: non-floating tensor {name} differs, "
                                  "it cannot be averaged")
    latest = max(loaded, key=lambda checkpoint: int(checkpoint.meta.get("steps") or 0))
    # not its validation either: ``evaluation`` and ``best_score`` describe the one source that was validated
    meta = {k: v for k, v in latest.meta.items()
            if k not in ("format", "versions", "files", META_HASH, "evaluation", "best_score")}
    meta[AVERAGED_KEY] = [{"checkpoint": str(c.path), "steps": c.meta.get("steps")} for c in loaded]
    return save_checkpoint(target, averaged, meta)


def check_world(meta: Mapping[str, Any], world_config: Any, where: Path | str = "checkpoint") -> None:
    """Raise ``CheckpointError`` if the checkpoint's world differs structurally from ``world_config``."""
    saved = dict(meta.get("world") or {})
    current = world_config.to_dict()
    if current.get("safety") != "sigmoid":  # the sharpness c only shapes the sigmoid projection: not used here
        for world in (saved, current):
            if isinstance(world.get("velocity_obstacle"), dict):
                world["velocity_obstacle"] = {k: v for k, v in world["velocity_obstacle"].items() if k != "sigmoid_sharpness"}
    for name in STRUCTURAL_FIELDS:
        if saved.get(name) != current.get(name):
            raise CheckpointError(
                f"checkpoint {where}: trained for {name}={saved.get(name)!r} but the world has {name}={current.get(name)!r} "
                f"(checkpoint is for robots={saved.get('robots')}, obstacles={saved.get('obstacles')}, "
                f"dynamics={saved.get('dynamics')!r})")
    different = sorted(k for k in current if k not in STRUCTURAL_FIELDS + EXPECTED_DIFFERENCES
                       and k in saved and saved[k] != current[k])
    if different:
        warnings.warn(f"checkpoint {where}: world parameters differ from training: "
                      + ", ".join(f"{k}={saved[k]!r}->{current[k]!r}" for k in different), stacklevel=3)


def load_state_dict_checked(module: torch.nn.Module, state: Mapping[str, torch.Tensor], where: Path | str) -> None:
    """``module.load_state_dict(state)`` with missing/unexpected keys and shape mismatches as ``CheckpointError``."""
    expected = module.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CheckpointError(f"checkpoint {where}: parameters do not match the network "
                              f"(missing {missing[:5]}{'...' if len(missing) > 5 else ''}, "
                              f"unexpected {unexpected[:5]}{'...' if len(unexpected) > 5 else ''})")
    for name, tensor in expected.items():
        if tuple(state[name].shape) != tuple(tensor.shape):
            raise CheckpointError(f"checkpoint {where}: parameter {name} has shape {tuple(state[name].shape)}, "
                                  f"the network expects {tuple(tensor.shape)}")
    module.load_state_dict(dict(state))


def prefixed(state: Mapping[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The entries of a flat state dict under ``prefix.`` with the prefix removed."""
    start = prefix + "."
    return {name[len(start):]: value for name, value in state.items() if name.startswith(start)}
