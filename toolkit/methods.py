"""The table of methods, defined once, and the ``N{robots}_K{obstacles}_{dynamics}`` configuration key.

Every method the toolkit knows is one ``Method`` row of ``METHODS``: its name (the registry name of its
``Policy``), the label and colour used by every table and figure, the module whose import registers its
``Policy`` (``toolkit.policy`` imports these), and for learned methods the trainer (``algorithm``, a key of
``toolkit.algorithms.ALGORITHMS``) and the world safety mode in training and at evaluation, and its ``role``:
one of the paper's methods, a reference row or an ablation (the paper's claims compare the paper's methods
only); which rows the paper reports results for, and which ``evaluate.results`` measures under both safety
layers (``paper_results``, ``safety_runs``).
``evaluate.compare``, ``evaluate.results``, ``evaluate.figures``, ``toolkit.ship``, ``toolkit.train`` and
``toolkit.policy`` read this table instead of keeping lists of their own. Adding a method is one row here
plus the module that registers it (and, if learned, its YAML ``toolkit/configs/<name>.yaml``).

``ConfigKey`` builds and parses the key that names checkpoint folders (``checkpoints/<method>/<key>/``),
comparison files (``results/compare/<key>.json``) and training run folders (``runs/<method>_<key>_s<seed>``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from envs.config import SAFETY_MODES

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT_ROOT = ROOT / "checkpoints"
CONFIG_DIR = Path(__file__).resolve().parent / "configs"
COMPARE_CHOICES: tuple[str, ...] = ("default", "shipped", "request")
ROLE_CHOICES: tuple[str, ...] = ("paper", "reference", "ablation")


@dataclass(frozen=True)
class Method:
    """One method: who it is, how it is shown, where it lives, how it is trained and evaluated."""

    name: str  # registry name of its Policy, CLI name, folder name under checkpoints/
    label: str  # display name in tables and figures
    color: str  # matplotlib colour, the same in every figure
    module: str  # the module whose import registers its Policy
    eval_safety: str  # world safety at evaluation and inference ("none": the method must be safe on its own)
    algorithm: str | None = None  # learned methods: the learner (key of toolkit.algorithms.ALGORITHMS); None: a planner
    train_safety: str | None = None  # learned methods: world safety while training
    compare: str = "default"  # "default": in evaluate.compare's default list; "shipped": once a checkpoint is shipped;
    # "request": only when named in --methods (reference variants)
    role: str = "paper"  # "paper": one of the paper's methods, a peer in its claims; "reference": a yardstick
    # (oracle, variants of a baseline); "ablation": a variant of a paper method (not the paper's recipe)
    paper_results: bool = False  # the paper reports results of it (Sec. IV): a row of RESULTS.md's collision table
    safety_runs: bool = False  # also measured under --safety vo and --safety min (RESULTS.md's safety section)

    def __post_init__(self) -> None:
        if self.eval_safety not in SAFETY_MODES:
            raise ValueError(f"{self.name}: eval_safety must be one of {SAFETY_MODES}, got {self.eval_safety!r}")
        if (self.algorithm is None) != (self.train_safety is None):
            raise ValueError(f"{self.name}: a learned method needs both algorithm and train_safety, a planner neither")
        if self.train_safety is not None and self.train_safety not in SAFETY_MODES:
            raise ValueError(f"{self.name}: train_safety must be one of {SAFETY_MODES}, got {self.train_safety!r}")
        if self.compare not in COMPARE_CHOICES:
            raise ValueError(f"{self.name}: compare must be one of {COMPARE_CHOICES}, got {self.compare!r}")
        if self.role not in ROLE_CHOICES:
            raise ValueError(f"{self.name}: role must be one of {ROLE_CHOICES}, got {self.role!r}")
        if self.paper_results and self.role != "paper":
            raise ValueError(f"{self.name}: paper_results needs role 'paper', got {self.role!r}")

    @property
    def learned(self) -> bool:
        return self.algorithm is not None

    @property
    def config_path(self) -> Path:
        """The training YAML of a learned method (``toolkit/configs/<name>.yaml``)."""
        return CONFIG_DIR / f"{self.name}.yaml"

    def shipped(self, root: Path = CHECKPOINT_ROOT) -> bool:
        """Whether any checkpoint of this method is shipped under ``root`` (``<root>/<name>/<key>/meta.json``)."""
        return self.learned and any((root / self.name).glob("*/meta.json"))


_ROWS: tuple[Method, ...] = (
    Method("marl", "MARL", "tab:red", "toolkit.learned", "none", "maddpg", "none", paper_results=True),
    Method("marl-rvo", "MARL+RVO", "tab:blue", "toolkit.learned", "min", "maddpg", "sigmoid", paper_results=True,
           safety_runs=True),
    Method("cppo", "C-PPO", "tab:orange", "toolkit.learned", "min", "ppo", "sigmoid", paper_results=True),
    Method("rvo", "RVO", "tab:green", "planners.rvo", "none", paper_results=True, safety_runs=True),
    Method("gap", "GAP", "tab:purple", "planners.gap_policy", "none", paper_results=True),
    Method("capt", "CAPT", "tab:brown", "planners.capt", "none"),
    Method("oracle", "Oracle (optimal assignment, shortest paths)", "black", "planners.oracle", "min",
           role="reference"),
    Method("rvo-keep", "RVO, paper's duplicate-goal rule", "tab:olive", "planners.variants", "none", compare="request",
           role="reference"),
    Method("gap-greedy", "GAP, greedy assignment, full speed", "tab:pink", "planners.variants", "none",
           compare="request", role="reference"),
    Method("oracle-labeled", "Oracle paths, fixed labeling (robot i -> goal i)", "dimgray", "planners.variants", "min",
           compare="request", role="reference"),
    Method("marl-rvo-assigned", "MARL+RVO, assignment-shaped reward (not the paper's)", "tab:cyan", "toolkit.learned",
           "min", "maddpg", "sigmoid", compare="shipped", role="ablation", safety_runs=True),
    Method("marl-assigned", "MARL, assignment-shaped reward (not the paper's)", "tab:gray", "toolkit.learned",
           "none", "maddpg", "none", compare="shipped", role="ablation"),
)
METHODS: dict[str, Method] = {m.name: m for m in _ROWS}
"""Every method, in the order of tables and legends."""
_SPARE_COLORS: tuple[str, ...] = ("tab:pink", "tab:olive", "tab:gray")


def method(name: str) -> Method:
    """The row of ``name`` (``ValueError`` naming the known methods otherwise)."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; valid: {list(METHODS)}") from None


def label(name: str) -> str:
    """The display name of ``name`` (the name itself for a method outside the table)."""
    return METHODS[name].label if name in METHODS else name


def color(name: str) -> str:
    """The fixed colour of ``name``; a method outside the table gets a stable spare colour."""
    return METHODS[name].color if name in METHODS else _SPARE_COLORS[sum(map(ord, name)) % len(_SPARE_COLORS)]


def learned_methods() -> tuple[str, ...]:
    """Names of the learned methods, in table order."""
    return tuple(m.name for m in _ROWS if m.learned)


def paper_methods() -> tuple[str, ...]:
    """Names of the paper's own methods (``role="paper"``), in table order: the peers of its claims."""
    return tuple(m.name for m in _ROWS if m.role == "paper")


def trainable_methods() -> tuple[str, ...]:
    """Learned methods that have a training YAML (``toolkit/configs/<name>.yaml``): what ``toolkit.train`` offers."""
    return tuple(m.name for m in _ROWS if m.learned and m.config_path.is_file())


def default_compare_methods(root: Path = CHECKPOINT_ROOT) -> tuple[str, ...]:
    """The methods ``evaluate.compare`` runs by default: every ``compare="default"`` row, and the
    ``compare="shipped"`` rows that have a checkpoint under ``root``."""
    return tuple(m.name for m in _ROWS if m.compare == "default" or (m.compare == "shipped" and m.shipped(root)))


def policy_modules() -> tuple[str, ...]:
    """The modules whose import registers every method's Policy (each once, in table order)."""
    return tuple(dict.fromkeys(m.module for m in _ROWS))


def ordered(names: Iterable[str]) -> list[str]:
    """``names`` in table order, names outside the table after them, sorted."""
    present = set(names)
    return [m for m in METHODS if m in present] + sorted(present - set(METHODS))


# --- the configuration key ---------------------------------------------------------------------------
_KEY = re.compile(r"N(\d+)_K(\d+)_(\w[\w-]*)")


@dataclass(frozen=True, order=True)
class ConfigKey:
    """A world structure ``(robots, obstacles, dynamics)``, named ``N{robots}_K{obstacles}_{dynamics}``."""

    robots: int
    obstacles: int
    dynamics: str

    @property
    def name(self) -> str:
        return f"N{self.robots}_K{self.obstacles}_{self.dynamics}"

    @property
    def label(self) -> str:
        return f"{self.robots} robots, {self.obstacles} obstacles, {self.dynamics}"

    def __str__(self) -> str:
        return self.name

    def run_name(self, method: str, seed: int) -> str:
        """A run's folder name, ``<method>_<key>_s<seed>``: ``toolkit.train``'s default ``--out`` under ``runs/``,
        a sweep trial's folder, a committed record's under ``results/training/``."""
        return f"{method}_{self.name}_s{seed}"

    @classmethod
    def parse(cls, text: str) -> "ConfigKey":
        """The key named ``text`` (exactly ``N<int>_K<int>_<dynamics>``; ``ValueError`` otherwise)."""
        match = _KEY.fullmatch(text)
        if match is None:
            raise ValueError(f"configuration key {text!r}: expected N<robots>_K<obstacles>_<dynamics>, "
                             "e.g. N3_K3_holonomic")
        return cls(int(match[1]), int(match[2]), match[3])

    @classmethod
    def of(cls, world: Any) -> "ConfigKey":
        """The key of a ``WorldConfig`` or of a world mapping (``{"robots", "obstacles", "dynamics", ...}``)."""
        get = world.get if isinstance(world, Mapping) else lambda name: getattr(world, name)
        return cls(int(get("robots")), int(get("obstacles")), str(get("dynamics")))
