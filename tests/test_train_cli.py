"""The training CLI end to end (tiny runs in-process), checkpoints, resume, determinism, errors."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from envs.config import WorldConfig
from envs.world import World
from toolkit import train
from toolkit.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from toolkit.evaluation import evaluate
from toolkit.policy import make_policy

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
# Tiny settings: 20-step episodes, 8 envs, small networks and batches, a few evaluation episodes.
TINY = ["--num-envs", "8", "--eval-every", "160", "--eval-episodes", "4", "--no-progress",
        "--set", "test_episodes=4", "--set", "select_episodes=4", "--set", "world.episode_length=20",
        "--set", "checkpoint_every=160"]
MADDPG_TINY = TINY + ["--set", "hidden=16", "--set", "batch_size=32", "--set", "learning_starts=64"]
CPPO_TINY = TINY + ["--set", "n_steps=16", "--set", "batch_size=64", "--set", "n_epochs=1", "--set", "net_arch=[16, 16]"]


def run(method: str, out: Path, timesteps: int, *extra: str) -> int:
    tiny = CPPO_TINY if method == "cppo" else MADDPG_TINY
    return train.main([method, "--timesteps", str(timesteps), "--out", str(out), *tiny, *extra])


def _act(policy, world: World) -> np.ndarray:
    policy.reset(world, np.arange(world.num_envs))
    return policy.act(world)


def evaluations(out: Path) -> list[dict[str, str]]:
    with open(out / "evaluations.csv") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("method", ["marl", "marl-rvo", "cppo"])
@pytest.mark.slow
def test_short_training_run_writes_a_checkpoint_that_loads_and_acts(method: str, tmp_path: Path) -> None:
    out = tmp_path / method
    steps = 256 if method == "cppo" else 320  # PPO collects whole rollouts of 16 x 8 transitions
    assert run(method, out, steps) == 0
    for name in ("config.yaml", "command.txt", "versions.json", "evaluations.csv", "results.json",
                 "latest/model.pt", "latest/meta.json", "best/model.pt"):
        assert (out / name).is_file(), name
    assert list((out / "tb").iterdir()), "no TensorBoard event files"
    rows = evaluations(out)
    # MADDPG's YAML re-selects (select_top 5): both validated checkpoints (latest/ is the second) on the third stream
    selection = [] if method == "cppo" else ["select", "select"]
    assert [r["split"] for r in rows] == ["val", "val", *selection, "test", "test"]
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 for r in rows)
    meta = json.loads((out / "latest" / "meta.json").read_text())
    assert meta["method"] == method and meta["steps"] == steps and meta["world"]["robots"] == 3
    assert meta["command"].startswith(f"python -m toolkit.train {method}")

    policy = make_policy(method, checkpoint=out)
    world_config = WorldConfig(episode_length=20)
    world = World(world_config.replace(safety=policy.safety), num_envs=2)
    world.reset(seed=1)
    policy.reset(world, np.array([1, 2]))
    actions = policy.act(world)
    assert actions.shape == (2, 3, 3) and np.isfinite(actions).all() and np.abs(actions).max() <= 1.0
    assert np.array_equal(actions, policy.act(world))  # deterministic
    result = evaluate(policy, world_config, episodes=3)
    assert result.info["safety"] == policy.safety

    from toolkit.ship import ship  # shipping copies best/ and writes a record from the run's own files
    shipped = ship(out, tmp_path / "shipped")
    assert (shipped / "model.pt").read_bytes() == (out / "best" / "model.pt").read_bytes()
    record = (shipped / "TRAINING.md").read_text()
    assert meta["command"] in record and f"{steps:,} environment transitions" in record
    assert np.array_equal(_act(make_policy(method, checkpoint=shipped), world),
                          _act(make_policy(method, checkpoint=out / "best"), world))


@pytest.mark.parametrize("method", ["marl-rvo", "cppo"])
@pytest.mark.slow
def test_double_integrator_run_trains_and_its_checkpoint_is_collision_free_under_min(method: str,
                                                                                     tmp_path: Path) -> None:
    out = tmp_path / method
    steps = 256 if method == "cppo" else 320
    assert run(method, out, steps, "--dynamics", "double_integrator") == 0
    meta = json.loads((out / "latest" / "meta.json").read_text())
    assert meta["world"]["dynamics"] == "double_integrator" and meta["world"]["safety"] == "sigmoid"
    assert meta["steps"] == steps and meta["inference_safety"] == "min"

    policy = make_policy(method, checkpoint=out)
    assert policy.safety == "min"
    world_config = WorldConfig(dynamics="double_integrator", episode_length=100)
    result = evaluate(policy, world_config, episodes=8)
    assert result.info["safety"] == "min" and result.collisions.sum() == 0
    world = World(WorldConfig(episode_length=20, safety="min"), num_envs=2)  # holonomic: not this checkpoint's
    world.reset(seed=1)
    with pytest.raises(CheckpointError, match="double_integrator"):
        policy.reset(world, np.array([1, 2]))


@pytest.mark.slow
def test_same_seed_same_run_gives_identical_parameters(tmp_path: Path) -> None:
    run("marl-rvo", tmp_path / "a", 240, "--seed", "3")
    run("marl-rvo", tmp_path / "b", 240, "--seed", "3")
    run("marl-rvo", tmp_path / "c", 240, "--seed", "4")
    a, b, c = (load_checkpoint(tmp_path / x / "latest").model for x in "abc")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(a[k], c[k]) for k in a)


@pytest.mark.slow
def test_resume_continues_the_step_counter_and_optimizer_state(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert run("marl-rvo", out, 160) == 0
    first = load_checkpoint(out / "latest", training=True)
    assert first.meta["steps"] == 160
    with pytest.raises(SystemExit, match="--resume"):
        run("marl-rvo", out, 320)  # the folder holds a run: refuse to overwrite it
    assert train.main(["marl-rvo", "--out", str(out), "--resume", "--timesteps", "320", "--no-progress"]) == 0
    second = load_checkpoint(out / "latest", training=True)
    assert second.meta["steps"] == 320
    assert second.training["updates"] > first.training["updates"]
    assert second.meta["wall_time_s"] >= first.meta["wall_time_s"]
    steps = [int(r["step"]) for r in evaluations(out) if r["split"] == "val"]
    assert steps == sorted(steps) and steps[-1] == 320
    lines = (out / "command.txt").read_text().splitlines()
    assert lines[-1].endswith("--resume --timesteps 320 --no-progress") and "# resumed" in lines
    with pytest.raises(SystemExit, match="robots"):
        train.main(["marl-rvo", "--out", str(out), "--resume", "--robots", "4", "--timesteps", "480"])


def test_resume_of_cppo_continues_the_step_counter(tmp_path: Path) -> None:
    out = tmp_path / "cppo"
    assert run("cppo", out, 128) == 0
    assert train.main(["cppo", "--out", str(out), "--resume", "--timesteps", "256", "--no-progress"]) == 0
    assert load_checkpoint(out / "latest").meta["steps"] == 256


@pytest.mark.slow
def test_a_validation_cut_by_ctrl_c_runs_on_resume(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    original = train.Run.validate
    cut = {"done": False}

    def interrupted(self: train.Run) -> None:
        if self.trainer.steps == 320 and not cut["done"]:  # Ctrl-C while the validation at 320 runs
            cut["done"] = True
            raise KeyboardInterrupt
        original(self)

    monkeypatch.setattr(train.Run, "validate", interrupted)
    out = tmp_path / "run"
    assert run("marl-rvo", out, 480) == train.INTERRUPTED
    assert load_checkpoint(out / "latest").meta["steps"] == 320  # saved at the step of the cut validation
    assert train.main(["marl-rvo", "--out", str(out), "--resume", "--timesteps", "480", "--no-progress"]) == 0
    steps = [int(r["step"]) for r in evaluations(out) if r["split"] == "val"]
    assert steps == [160, 320, 480]  # the cut one once, on resume; none twice


@pytest.mark.slow
def test_ctrl_c_saves_the_latest_checkpoint_and_exits_cleanly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from toolkit.maddpg import MADDPGTrainer

    original = MADDPGTrainer.train_step

    def interrupted(self: MADDPGTrainer) -> None:
        if self.steps >= 96:
            raise KeyboardInterrupt
        original(self)

    monkeypatch.setattr(MADDPGTrainer, "train_step", interrupted)
    out = tmp_path / "run"
    assert run("marl", out, 10_000) == train.INTERRUPTED
    assert load_checkpoint(out / "latest").meta["steps"] == 96


@pytest.mark.slow
def test_sigusr1_ends_the_run_early_with_its_held_out_test(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``kill -USR1`` mid-run: training stops at the next batched step, then the run finishes as at its time
    limit (final validation, latest/, the held-out test of latest and best, results.json) and exits 0."""
    import os
    import signal

    from toolkit.maddpg import MADDPGTrainer

    original = MADDPGTrainer.train_step

    def signalled(self: MADDPGTrainer) -> None:
        if self.steps == 96:
            os.kill(os.getpid(), signal.SIGUSR1)
        original(self)

    monkeypatch.setattr(MADDPGTrainer, "train_step", signalled)
    handler = signal.getsignal(signal.SIGUSR1)
    out = tmp_path / "run"
    assert run("marl-rvo", out, 10_000) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["steps"] == 104  # the step that was running when the signal came (8 envs a step)
    assert results["test_latest"]["episodes"] == 4 and results["test_best"]["episodes"] == 4
    assert [r["split"] for r in evaluations(out)][-2:] == ["test", "test"]
    assert load_checkpoint(out / "latest").meta["steps"] == 104
    assert signal.getsignal(signal.SIGUSR1) is handler  # handler restored


@pytest.mark.slow
def test_sigint_in_a_subprocess_saves_and_exits_with_130(tmp_path: Path) -> None:
    import signal
    import time

    out = tmp_path / "run"
    command = [sys.executable, "-m", "toolkit.train", "marl", "--timesteps", "100000000", "--out", str(out), *MADDPG_TINY,
               "--set", "eval_every=0"]
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # even under nohup &
    deadline = time.time() + 60
    while not (out / "command.txt").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 130, output
    assert "interrupted at step" in output and "Traceback" not in output
    assert load_checkpoint(out / "latest").meta["steps"] > 0


@pytest.mark.slow
def test_checkpoint_round_trip_and_clear_errors(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run("marl-rvo", out, 160)
    checkpoint = load_checkpoint(out / "latest", method="marl-rvo", world_config=WorldConfig(episode_length=20), training=True)
    copy = tmp_path / "copy"
    save_checkpoint(copy, checkpoint.model, {k: v for k, v in checkpoint.meta.items() if k not in ("files", "versions", "format")},
                    training=checkpoint.training)
    again = load_checkpoint(copy, training=True)
    assert all(torch.equal(checkpoint.model[k], again.model[k]) for k in checkpoint.model)
    assert again.meta["steps"] == checkpoint.meta["steps"]
    assert not list(copy.glob(".*.tmp"))  # atomic writes leave no temporaries

    with pytest.raises(CheckpointError, match="robots=3.*robots=4"):
        load_checkpoint(copy, world_config=WorldConfig(robots=4))
    world = World(WorldConfig(robots=4, obstacles=3), num_envs=1)
    world.reset(seed=0)
    policy = make_policy("marl-rvo", checkpoint=copy)  # MLP networks (the default): sized for N = 3 only
    with pytest.raises(CheckpointError, match=r"is for robots, obstacles, dynamics = \(3, 3, 'holonomic'\)"):
        policy.reset(world, np.zeros(1, dtype=np.int64))
    with pytest.raises(CheckpointError, match="method 'marl-rvo', not 'cppo'"):
        make_policy("cppo", checkpoint=copy)

    corrupt = tmp_path / "corrupt"
    shutil.copytree(copy, corrupt)
    data = bytearray((corrupt / "model.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (corrupt / "model.pt").write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="model.pt is corrupt"):
        load_checkpoint(corrupt)
    (corrupt / "meta.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="meta.json is corrupt"):
        load_checkpoint(corrupt)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "nowhere")

    # a tensor of the wrong shape (e.g. another hidden size) is reported by name
    model = dict(checkpoint.model)
    weight = next(k for k in model if k.startswith("actors.") and k.endswith("weight"))
    model[weight] = torch.zeros(3, 3)
    bad = tmp_path / "bad"
    save_checkpoint(bad, model, {k: v for k, v in checkpoint.meta.items() if k not in ("files", "versions", "format")})
    with pytest.raises(CheckpointError, match=rf"{weight.removeprefix('actors.')} has shape \(3, 3\)"):
        make_policy("marl-rvo", checkpoint=bad)


def test_config_overrides_and_errors() -> None:
    config = train.load_config("marl-rvo")
    assert config["algo"]["actor_lr"] == pytest.approx(1e-3) and isinstance(config["algo"]["actor_lr"], float)
    train.apply_override(config, "hidden=32")
    train.apply_override(config, "world.reward.heading_weight=0.5")
    train.apply_override(config, "actor_lr=1e-4")
    train.apply_override(config, "episode_length=50")
    assert config["algo"]["hidden"] == 32 and config["algo"]["actor_lr"] == pytest.approx(1e-4)
    assert config["world"]["reward"]["heading_weight"] == 0.5 and config["world"]["episode_length"] == 50
    with pytest.raises(SystemExit, match="unknown key"):
        train.apply_override(config, "hiden=3")
    with pytest.raises(SystemExit, match="unknown MADDPG parameter"):
        train.build_trainer(config | {"algo": {"nope": 1}}, WorldConfig())
    train_world, eval_world = train.world_configs(config)
    assert (train_world.safety, eval_world.safety) == ("sigmoid", "min")


def test_a_recipe_is_the_command_without_its_seed_folder_and_time_limit() -> None:
    """Seeds of one recipe: what is left of a train command once the seed, run folder, time limit and progress bar
    are dropped, ``--set`` in any order; anything that changes what is trained tells recipes apart."""
    base = "python -m toolkit.train marl-rvo --robots 4 --obstacles 3"
    recipe = train.command_recipe(f"{base} --seed 1 --time-limit 44 --out runs/a --set algo.critic=set "
                                  "--set algo.n_step=3 --no-progress")
    assert recipe == train.command_recipe(f"{base} --set algo.n_step=3 --out runs/b --seed 7 --set algo.critic=set")
    for other in ("--set algo.critic=set", "--set algo.critic=set --set algo.n_step=3 --robots 5",
                  "--set algo.critic=set --set algo.n_step=3 --init-from checkpoints/x",
                  "--set algo.critic=set --set algo.n_step=3 --num-envs 32"):
        assert train.command_recipe(f"{base} {other}") != recipe, other
    for bad in ("python -m evaluate.compare --robots 3", "python -m toolkit.train no-such-method"):
        with pytest.raises(ValueError, match="command"):
            train.command_recipe(bad)


def test_config_base_inherits_and_overrides(tmp_path: Path) -> None:
    marl, marl_rvo = train.load_config("marl"), train.load_config("marl-rvo")
    assert marl["algo"] == marl_rvo["algo"]  # MARL differs from MARL+RVO only in the safety layer
    assert (marl["train_safety"], marl["eval_safety"], marl["method"]) == ("none", "none", "marl")
    assert marl_rvo["train_safety"] == "sigmoid"
    user = tmp_path / "mine.yaml"
    user.write_text("base: marl-rvo\nmethod: marl-rvo\nalgo:\n  hidden: 32\nworld:\n  reward:\n    heading_weight: 0.5\n")
    mine = train.load_config("marl-rvo", user)
    assert mine["algo"]["hidden"] == 32 and mine["algo"]["actor_reg"] == marl_rvo["algo"]["actor_reg"]
    assert mine["world"]["reward"] == {**marl_rvo["world"]["reward"], "heading_weight": 0.5}
    (tmp_path / "loop.yaml").write_text("base: loop\n")
    with pytest.raises(SystemExit, match="base must name another"):
        train.load_config("marl", tmp_path / "loop.yaml")


def test_world_differences_warn_only_where_they_matter() -> None:
    import warnings

    from toolkit.checkpoint import check_world

    meta = {"world": WorldConfig(safety="sigmoid").replace(max_speed=0.5).to_dict()}
    meta["world"]["velocity_obstacle"] = {**meta["world"]["velocity_obstacle"], "sigmoid_sharpness": 1000.0}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the min projection does not read c: no warning
        check_world(meta, WorldConfig(safety="min"))
    with pytest.warns(UserWarning, match="sigmoid_sharpness"):
        check_world(meta, WorldConfig(safety="sigmoid"))
    with pytest.warns(UserWarning, match="max_speed"):
        check_world(meta, WorldConfig(safety="min", max_speed=0.4))
    with pytest.raises(CheckpointError, match="robots"):
        check_world(meta, WorldConfig(robots=4))


# --- shipping, checkpoint integrity, CLI checks, learner statistics (issue 10) ---------------------------
def _fake_run(root: Path, name: str, success_rate: float, collisions: int = 0, ttg: float = 3.0) -> Path:
    """A finished run folder as ``toolkit.train`` leaves it, with a held-out test result of our choosing."""
    import yaml

    run_dir = root / name
    config = train.load_config("marl-rvo")
    config["world"].update(robots=3, obstacles=3, dynamics="holonomic")
    config["algo"]["seed"] = 0
    (run_dir).mkdir(parents=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    (run_dir / "command.txt").write_text(f"python -m toolkit.train marl-rvo --out {name}\n")
    (run_dir / "versions.json").write_text("{}\n")
    test = {"episodes": 500, "success_rate": success_rate, "mean_time_to_goal": ttg, "collisions": collisions,
            "collision_episodes": min(collisions, 500), "coverage_rate": success_rate, "mean_return": -10.0}
    (run_dir / "results.json").write_text(json.dumps({"steps": 640, "wall_time_s": 60.0, "test_best": test,
                                                      "test_latest": test, "best_steps": 640}))
    save_checkpoint(run_dir / "best", {"w": torch.full((2,), success_rate)},
                    {"method": "marl-rvo", "world": WorldConfig().to_dict(), "steps": 640,
                     "evaluation": {"success_rate": success_rate, "step": 640}})
    return run_dir


def test_ship_refuses_a_worse_checkpoint_unless_forced_and_says_what_it_replaced(tmp_path: Path, capsys) -> None:
    from toolkit.ship import main as ship_main

    dest = tmp_path / "shipped"
    good, worse, better = (_fake_run(tmp_path, n, s) for n, s in (("good", 0.9), ("worse", 0.0), ("better", 0.95)))
    ship_main([str(good), "--dest", str(dest)])
    shipped = (dest / "model.pt").read_bytes()
    with pytest.raises(SystemExit, match=r"worse.*90\.0%.*0\.0%.*--force"):
        ship_main([str(worse), "--dest", str(dest)])
    assert (dest / "model.pt").read_bytes() == shipped  # untouched
    ship_main([str(better), "--dest", str(dest)])
    out = capsys.readouterr().out
    assert "replaced" in out and "90.0%" in out and "95.0%" in out
    assert (dest / "model.pt").read_bytes() == (better / "best" / "model.pt").read_bytes()
    ship_main([str(worse), "--dest", str(dest), "--force"])
    assert "replaced" in capsys.readouterr().out
    assert json.loads((dest / "results.json").read_text())["test_best"]["success_rate"] == 0.0
    # equal success: fewer collisions, then a shorter time to goal, decide
    same_but_collides = _fake_run(tmp_path, "collides", 0.0, collisions=3)
    with pytest.raises(SystemExit, match="worse"):
        ship_main([str(same_but_collides), "--dest", str(dest)])


def test_meta_json_is_covered_by_the_checkpoint_hashes(tmp_path: Path) -> None:
    directory = save_checkpoint(tmp_path / "ckpt", {"w": torch.ones(3)},
                                {"method": "marl-rvo", "algo": {"goal_order": "world"}, "seed": 0})
    assert load_checkpoint(directory).meta["algo"] == {"goal_order": "world"}
    meta = json.loads((directory / "meta.json").read_text())
    meta["algo"]["goal_order"] = "nearest"  # an edit that keeps the file valid JSON
    (directory / "meta.json").write_text(json.dumps(meta, indent=2))
    with pytest.raises(CheckpointError, match="meta.json.*edited"):
        load_checkpoint(directory)


def test_every_shipped_checkpoint_verifies_its_meta_hash() -> None:
    from toolkit.checkpoint import read_meta

    folders = sorted((ROOT / "checkpoints").glob("*/*/meta.json"))
    assert folders
    for meta_path in folders:
        assert "meta_sha256" in read_meta(meta_path.parent), meta_path


@pytest.mark.parametrize("flag,value", [("--timesteps", "0"), ("--timesteps", "-5"), ("--time-limit", "0"),
                                        ("--time-limit", "-1.5"), ("--stop-at-success", "1.5"),
                                        ("--stop-at-success", "-0.1")])
def test_timesteps_and_time_limit_must_be_positive(tmp_path: Path, flag: str, value: str, capsys) -> None:
    with pytest.raises(SystemExit):
        train.main(["marl", "--out", str(tmp_path / "run"), flag, value, "--no-progress"])
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_world_settings_in_the_wrong_section_are_world_errors(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match=r"^world config: obstacles"):  # too many obstacles to place
        train.main(["marl", "--obstacles", "40", "--out", str(tmp_path / "a"), "--no-progress"])
    with pytest.raises(SystemExit, match=r"world setting.*robot_radius.*world\.robot_radius"):
        train.main(["marl", "--set", "algo.robot_radius=0.1", "--out", str(tmp_path / "b"), "--no-progress"])
    with pytest.raises(SystemExit, match=r"algo setting.*hidden.*algo\.hidden"):
        train.main(["marl", "--set", "world.hidden=8", "--out", str(tmp_path / "c"), "--no-progress"])


def _episodes_seen_by_the_world(world: World) -> list[dict[str, float]]:
    """Wrap ``world.step`` and rebuild every finished episode's statistics from the raw step results."""
    finished: list[dict[str, float]] = []
    returns, lengths, collisions = (np.zeros(world.num_envs) for _ in range(3))
    step = world.step

    def recording(actions: np.ndarray):
        result = step(actions)
        returns[:] += result.rewards
        lengths[:] += 1
        collisions[:] += result.collisions
        for i in np.flatnonzero(result.terminated | result.truncated):
            finished.append({"return": float(returns[i]), "length": int(lengths[i]), "collisions": int(collisions[i]),
                             "success": float(bool(result.success[i]) and collisions[i] == 0)})
            returns[i] = lengths[i] = collisions[i] = 0
        return result

    world.step = recording
    return finished


@pytest.mark.parametrize("method", ["marl", "cppo"])
@pytest.mark.slow
def test_both_learners_log_the_same_episode_statistics(method: str) -> None:
    """Both learners' ``finished`` episodes (return, length, success, collisions) agree with the world's own step
    results, with success meaning "every goal covered and no collision in the episode"."""
    config = train.load_config(method)
    for assignment in (CPPO_TINY if method == "cppo" else MADDPG_TINY)[8::2]:  # the --set values
        train.apply_override(config, assignment)
    config["world"].update(episode_length=20)
    config["algo"]["num_envs"] = 16
    world = WorldConfig().replace(**config["world"], safety="none")  # no safety layer: contacts happen
    trainer = train.build_trainer(config, world)
    expected = _episodes_seen_by_the_world(trainer.env.world if method == "cppo" else trainer.world)
    trainer.learn(640)
    assert trainer.finished and len(trainer.finished) == len(expected)
    assert all(set(e) == set(train.EPISODE_KEYS) for e in trainer.finished)
    assert sum(e["collisions"] for e in expected) > 0  # the check below means something
    key = lambda e: (e["length"], e["collisions"], e["success"], round(e["return"], 6))  # noqa: E731
    assert sorted(map(key, trainer.finished)) == sorted(map(key, expected))


def test_cppo_honours_timesteps_and_its_progress_bar_keeps_its_total(tmp_path: Path, monkeypatch) -> None:
    import tqdm

    bars = []

    class Recorded(tqdm.tqdm):
        def close(self) -> None:
            bars.append((self.n, self.total))
            super().close()

    monkeypatch.setattr(tqdm, "tqdm", Recorded)
    argv = [a for a in CPPO_TINY if a != "--no-progress"]
    assert train.main(["cppo", "--timesteps", "160", "--out", str(tmp_path / "run"), *argv]) == 0  # rollout: 128
    assert load_checkpoint(tmp_path / "run" / "latest").meta["steps"] == 160
    assert bars[0] == (160, 160)


@pytest.mark.slow
def test_a_second_ctrl_c_during_a_save_waits_for_the_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C while the files are written (a replay buffer takes seconds) must not leave model.pt of one save
    beside meta.json of another: the signal is held until meta.json is written, then raised once."""
    import os
    import signal

    import toolkit.checkpoint as checkpoint_module

    out = tmp_path / "run"
    run("marl", out, 96)
    before = load_checkpoint(out / "latest")
    handler = signal.getsignal(signal.SIGINT)  # default_int_handler, or SIG_IGN under nohup &
    original = checkpoint_module.atomic_write_bytes
    written: list[str] = []

    def write_then_signal(path: Path, data: bytes) -> None:
        original(path, data)
        written.append(Path(path).name)
        os.kill(os.getpid(), signal.SIGINT if len(written) == 1 else signal.SIGTERM)  # mid-save, twice

    monkeypatch.setattr(checkpoint_module, "atomic_write_bytes", write_then_signal)
    model = {k: v + 1.0 for k, v in before.model.items()}
    with pytest.raises(KeyboardInterrupt, match="during a checkpoint save"):
        meta = {k: v for k, v in before.meta.items() if k not in ("format", "versions", "files", "meta_sha256")}
        checkpoint_module.save_checkpoint(out / "latest", model, {**meta, "steps": 97})
    assert len(written) >= 1
    after = load_checkpoint(out / "latest")  # complete and consistent: the new model with the new meta
    assert after.meta["steps"] == 97
    assert all(torch.equal(after.model[k], model[k]) for k in model)
    assert signal.getsignal(signal.SIGINT) is handler  # handlers restored


@pytest.mark.slow
def test_curriculum_stops_a_stage_at_its_threshold_and_warm_starts_the_next(tmp_path: Path) -> None:
    """Stage 0 (one robot) ends at its first validation (threshold 0: any success rate meets it) with its
    held-out test; stage 1 (two robots) starts from stage 0's best/, records it as its parent and counts the
    chain's wall time from it."""
    from toolkit import curriculum

    out = tmp_path / "chain"
    tiny = [item for pair in zip(["--set"] * 7, ["eval_every=160", "eval_episodes=4", "test_episodes=4",
                                                 "select_episodes=4", "world.episode_length=20", "checkpoint_every=160",
                                                 "algo.num_envs=8"])
            for item in pair]
    assert curriculum.main(["marl-rvo", "--stage", "1:0:0.0", "--stage", "2:0", "--budget", "30", "--timesteps", "320",
                            "--out", str(out), *tiny, "--set", "hidden=16", "--set", "batch_size=32",
                            "--set", "learning_starts=64", "--set", "algo.critic=team",
                            "--stage-set", "1:algo.shaping_precision=3.0",
                            "--no-progress"]) == 0
    record = json.loads((out / "curriculum.json").read_text())
    assert [r["stage"]["robots"] for r in record] == [1, 2]
    first, second = out / "stage0_N1_K0", out / "stage1_N2_K0"
    results = json.loads((first / "results.json").read_text())
    assert results["steps"] == 160 and record[0]["stopped_at_threshold"]  # the first validation, not 320
    assert [r["split"] for r in evaluations(first)] == ["val", "select", "test", "test"]  # best/ = latest/
    child = load_checkpoint(second / "latest").meta
    assert child["steps"] == 320 and child["world"]["robots"] == 2 and child["algo"]["shaping_precision"] == 3.0
    assert load_checkpoint(first / "latest").meta["algo"]["shaping_precision"] != 3.0  # stage-set: stage 1 only
    assert Path(child["parent"]["checkpoint"]).resolve() == (first / "best").resolve()
    assert child["chain_wall_time_s"] > child["wall_time_s"] > 0


@pytest.mark.parametrize("argv,message", [
    (["--stage", "3"], "expected N:K"), (["--stage", "3:3:2"], "STOP must be"),
    (["--stage", "3:3", "--stage-set", "1:algo.hidden=8"], "stage 1 does not exist"),
    (["--stage", "3:3", "--stage-set", "algo.hidden=8"], "expected I:KEY=VALUE"),
    (["--stage", "3:3", "--budget", "0"], "--budget must be")])
def test_curriculum_rejects_bad_stages(tmp_path: Path, argv: list[str], message: str, capsys) -> None:
    from toolkit import curriculum

    budget = [] if "--budget" in argv else ["--budget", "10"]
    with pytest.raises(SystemExit):
        curriculum.main(["marl-rvo", *argv, *budget, "--out", str(tmp_path / "chain"), "--no-progress"])
    assert message in capsys.readouterr().err
    assert not (tmp_path / "chain").exists()
