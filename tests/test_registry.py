"""The method table (toolkit/methods.py), the learner registry (toolkit/algorithms.py) and the policy registry agree.

The table and ``ALGORITHMS`` are the only lists: every other place (the trainers' CLI, the learned policies, the
planners' own ``safety``) must say the same as they do, and these tests fail as soon as one drifts.
"""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from envs.config import WorldConfig
from toolkit.algorithms import ALGORITHMS, Trainer, algorithm
from toolkit.dataclass_io import DictConfig
from toolkit.learned import LearnedPolicy
from toolkit.methods import METHODS, Method
from toolkit.policy import POLICIES, available_policies, policy_class

LEARNED_ROWS = [m for m in METHODS.values() if m.learned]
CLASSICAL_ROWS = [m for m in METHODS.values() if not m.learned]
PROTOCOL_METHODS = sorted(n for n, v in vars(Trainer).items() if callable(v) and not n.startswith("_"))
PROTOCOL_ATTRIBUTES = sorted(Trainer.__annotations__)


def test_the_protocol_lists_what_run_drives() -> None:
    assert {"learn", "act", "load", "model_state", "training_state", "replay_state"} <= set(PROTOCOL_METHODS)
    assert {"config", "steps", "obs_dim", "action_dim", "updates", "finished"} <= set(PROTOCOL_ATTRIBUTES)


@pytest.mark.parametrize("row", LEARNED_ROWS, ids=lambda m: m.name)
def test_every_learned_row_names_a_registered_algorithm_whose_policy_base_runs_it(row: Method) -> None:
    assert row.algorithm in ALGORITHMS, f"{row.name}: algorithm {row.algorithm!r} is not in toolkit.algorithms"
    base = ALGORITHMS[row.algorithm].policy_base()
    assert issubclass(base, LearnedPolicy)
    registered = policy_class(row.name)
    assert issubclass(registered, base) and registered.algorithm == row.algorithm
    assert registered.safety == row.eval_safety


def test_an_unknown_algorithm_is_refused_naming_the_known_ones() -> None:
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'; valid: .*maddpg.*ppo"):
        algorithm("dqn")


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_each_registered_trainer_provides_the_trainer_protocol(name: str) -> None:
    record = ALGORITHMS[name]
    config_class, trainer_class = record.config_class(), record.trainer_class()
    assert dataclasses.is_dataclass(config_class) and issubclass(config_class, DictConfig)
    for member in PROTOCOL_METHODS:  # the methods, with the protocol's parameter names
        implemented = getattr(trainer_class, member, None)
        assert callable(implemented), f"{trainer_class.__name__} has no method {member}"
        assert (list(inspect.signature(implemented).parameters)
                == list(inspect.signature(getattr(Trainer, member)).parameters)), member
    # The data attributes are set on construction (no training): build one on a small world.
    sizes = {"num_envs": 4} if "num_envs" in {f.name for f in dataclasses.fields(config_class)} else {}
    trainer = trainer_class(config_class(**sizes), WorldConfig(robots=2, obstacles=1, episode_length=20))
    missing = [a for a in PROTOCOL_ATTRIBUTES if not hasattr(trainer, a)]
    assert not missing, f"{trainer_class.__name__} lacks {missing}"
    assert isinstance(trainer, Trainer) and trainer.steps == 0 and trainer.finished == []
    assert isinstance(trainer.config, config_class)


@pytest.mark.parametrize("row", CLASSICAL_ROWS, ids=lambda m: m.name)
def test_each_planner_declares_the_safety_of_its_row(row: Method) -> None:
    # Planners sit below the table (planners < toolkit) and declare their own safety: it must be the row's.
    assert policy_class(row.name).safety == row.eval_safety


def test_every_row_is_a_policy_registered_by_the_rows_module() -> None:
    registered = set(available_policies())
    assert set(METHODS) <= registered, f"rows without a registered policy: {sorted(set(METHODS) - registered)}"
    wrong = {name: POLICIES[name].__module__ for name, row in METHODS.items() if POLICIES[name].__module__ != row.module}
    assert not wrong, f"registered by another module than the row's: {wrong}"


def test_paper_results_rows_are_paper_methods_and_cover_the_papers_numbers() -> None:
    from evaluate.results.claims import PAPER_COLLISIONS

    with pytest.raises(ValueError, match="paper_results needs role 'paper'"):
        Method("x", "X", "black", "planners.rvo", "none", role="reference", paper_results=True)
    assert all(METHODS[m].paper_results for m in PAPER_COLLISIONS)  # Table I's methods are rows the paper reports on


def test_the_collision_table_shows_the_methods_the_paper_reports_on_and_no_other() -> None:
    from pathlib import Path

    from evaluate.results.loading import load_results
    from evaluate.results.reference import SAFETY_METHODS, VO_ONLY_LABEL, extra_runs
    from evaluate.results.rendering import section_paper_table

    root = Path(__file__).resolve().parents[1]
    results = load_results(root / "results", root / "checkpoints")
    rows = [line for line in section_paper_table(results) if line.startswith("| ") and not line.startswith("| method")]
    shown = {row.split(" | ")[0][2:] for row in rows} - {VO_ONLY_LABEL}
    assert shown == {m.label for m in METHODS.values() if m.paper_results}
    measured = {m for entry in results.configs.values() for m in entry.methods}
    assert {"oracle", "rvo-keep", "marl-rvo-assigned"} <= measured  # measured, yet none is one of the paper's rows
    assert all(set(r.methods) == set(SAFETY_METHODS) for r in extra_runs() if r.safety is not None)
    assert set(SAFETY_METHODS) == {m.name for m in METHODS.values() if m.safety_runs}
