"""Training sweeps (``python -m toolkit.sweep``): sweep files, local Ray, a Ray head joined by address, the
local process pool, skip and resume, the summary; and training curves that say how many seeds they hold."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from evaluate.figures import training_curves
from evaluate.figures.runs import TrainingRun, load_runs
from toolkit import sweep as sweep_cli
from toolkit.checkpoint import load_checkpoint
from toolkit.sweeps.spec import SweepError, Trial, TrialSettings, load_sweep

ROOT = Path(__file__).resolve().parents[1]
HAS_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAS_RAY, reason="Ray is not installed (pip install -e '.[cluster]')")
SMOKE = ["marl-rvo_N3_K3_holonomic_s0", "cppo_N3_K3_holonomic_s0"]
ENV = dict(os.environ, OMP_NUM_THREADS="1", RAY_USAGE_STATS_ENABLED="0")


def sweep(*args: str, timeout: float = 150) -> subprocess.CompletedProcess:
    """``python -m toolkit.sweep ARGS`` in a subprocess (as a user runs it)."""
    return subprocess.run([sys.executable, "-m", "toolkit.sweep", *args, "--refresh", "0.5"], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def summary(out: Path) -> dict[str, dict[str, str]]:
    with (out / "summary.csv").open(newline="") as handle:
        return {row["trial"]: row for row in csv.DictReader(handle)}


def attempt(out: Path, trial: str) -> tuple[float, float]:
    """(start, end) epoch seconds of a trial's last attempt (its ``sweep.json``)."""
    status = json.loads((out / trial / "sweep.json").read_text())
    return status["started_at"], status["ended_at"]


def assert_finished(out: Path, trials: list[str], statuses: set[str] = frozenset({"done"})) -> None:
    rows = summary(out)
    assert list(rows) == trials
    for trial in trials:
        folder = out / trial
        for name in ("config.yaml", "command.txt", "evaluations.csv", "results.json", "latest/meta.json", "best/meta.json"):
            assert (folder / name).is_file(), f"{trial}: {name}"
        results = json.loads((folder / "results.json").read_text())
        config = yaml.safe_load((folder / "config.yaml").read_text())
        assert results["steps"] == config["timesteps"] == int(rows[trial]["steps"])
        assert rows[trial]["status"] in statuses and float(rows[trial]["test_best_success"]) >= 0.0
        assert config["algo"]["torch_threads"] == 1


@pytest.fixture(scope="module")
def local_smoke(tmp_path_factory) -> Path:
    """The smoke sweep with ``--backend local`` and 2 CPUs (no Ray involved)."""
    out = tmp_path_factory.mktemp("local") / "smoke"
    result = sweep("smoke", "--out", str(out), "--backend", "local", "--cpus", "2")
    assert result.returncode == 0, result.stdout + result.stderr
    return out


@pytest.fixture(scope="module")
def ray_smoke(tmp_path_factory) -> Path:
    """The smoke sweep on a local Ray with 2 CPUs (the default backend)."""
    if not HAS_RAY:
        pytest.skip("Ray is not installed (pip install -e '.[cluster]')")
    out = tmp_path_factory.mktemp("ray") / "smoke"
    result = sweep("smoke", "--out", str(out), "--cpus", "2")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "local Ray, 2 CPUs" in result.stdout
    return out


# --- sweep files -------------------------------------------------------------------------------------
def test_paper_sweep_is_every_configuration_of_the_papers_figures_with_three_seeds() -> None:
    paper = load_sweep("paper")
    configurations: dict[tuple[str, int, int, str], list[int]] = {}
    for trial in paper.trials:
        configurations.setdefault((trial.method, trial.robots, trial.obstacles, trial.dynamics), []).append(trial.seed)
    curves = {(m, 3, k, d) for m in ("marl-rvo", "cppo") for k in (2, 3, 4) for d in ("holonomic", "unicycle")}
    time_to_goal = {(m, 3, k, "holonomic") for m in ("marl", "marl-rvo") for k in (2, 3, 4)}
    robots = {(m, n, 3, "holonomic") for m in ("marl", "marl-rvo") for n in (3, 4, 5)}
    assert set(configurations) == curves | time_to_goal | robots
    assert all(sorted(seeds) == [0, 1, 2] for seeds in configurations.values())
    assert len(paper.trials) == len({t.name for t in paper.trials}) == 57
    seeds = [trial.seed for trial in paper.trials]  # seed-major: a sweep cut short has one run of everything first
    assert seeds == sorted(seeds) and paper.trials[0].name == "marl-rvo_N3_K2_holonomic_s0"
    assert [t.name[:-1] for t in paper.trials[:19]] == [t.name[:-1] for t in paper.trials[19:38]]
    for trial in paper.trials:
        overrides = dict(trial.settings.overrides)
        assert trial.settings.threads == 1 and trial.settings.time_limit is None
        if trial.method == "cppo":
            assert trial.settings.timesteps == 3_000_000
        else:  # MADDPG trials resume with their replay buffer
            assert trial.settings.timesteps == 8_000_000 and overrides["algo.save_replay"] is True
    smoke = load_sweep("smoke")
    assert [t.name for t in smoke.trials] == SMOKE and smoke.out == Path("runs/sweeps/smoke")


def test_a_trial_is_a_train_command_line_the_trainer_accepts(tmp_path) -> None:
    from toolkit import train

    settings = TrialSettings(threads=2, timesteps=5000, time_limit=1.5, eval_every=0,
                             overrides=(("algo.save_replay", True), ("world.reward.heading_weight", 0.5),
                                        ("algo.net_arch", [16, 16])))
    trial = Trial("cppo", 4, 2, "unicycle", 7, settings)
    assert trial.name == "cppo_N4_K2_unicycle_s7"
    args = train.parse_args(trial.train_args(tmp_path / trial.name))
    config, out = train.resolve_config(args)
    assert out == tmp_path / trial.name and args.time_limit == 1.5 and args.no_progress and not args.resume
    assert config["timesteps"] == 5000 and config["eval_every"] == 0
    assert {"robots": 4, "obstacles": 2, "dynamics": "unicycle"}.items() <= config["world"].items()
    assert config["world"]["reward"]["heading_weight"] == 0.5
    assert config["algo"]["seed"] == 7 and config["algo"]["torch_threads"] == 2
    assert config["algo"]["net_arch"] == [16, 16] and config["algo"]["save_replay"] is True
    assert train.parse_args(trial.train_args(tmp_path, resume=True, time_limit=0.25)).time_limit == 0.25


@pytest.mark.parametrize("text, message", [
    ("grids: [{methods: [dqn], robots: 3, obstacles: 3, dynamics: holonomic, seeds: 0}]", "unknown method 'dqn'"),
    ("grids: [{methods: marl, robots: 3, obstacles: 3, dynamics: wheels, seeds: 0}]", "unknown dynamics 'wheels'"),
    ("grids: [{methods: marl, robots: 0, obstacles: 3, dynamics: holonomic, seeds: 0}]", "robots: expected integers >= 1"),
    ("grids: [{methods: marl, robots: 3, obstacles: 3, dynamics: holonomic}]", "missing 'seeds'"),
    ("grid: []", "unknown key(s) ['grid']"),
    ("defaults: {threads: 0}\ngrids: [{methods: marl, robots: 3, obstacles: 3, dynamics: holonomic, seeds: 0}]",
     "defaults.threads: expected an integer >= 1"),
    ("defaults: {timelimit: 5}\ngrids: [{methods: marl, robots: 3, obstacles: 3, dynamics: holonomic, seeds: 0}]",
     "unknown trial setting(s) ['timelimit']"),
    ("defaults: {set: {algo.torch_threads: 4}}\ngrids: [{methods: marl, robots: 3, obstacles: 3, dynamics: holonomic, "
     "seeds: 0}]", "use the trial setting 'threads'"),
    ("grids: [{methods: marl, robots: 3, obstacles: 3, dynamics: holonomic, seeds: 0},\n"
     "        {methods: marl, robots: 3, obstacles: 3, dynamics: holonomic, seeds: 0, timesteps: 10}]",
     "also in an earlier grid with other settings"),
])
def test_bad_sweep_files_are_refused_naming_the_key(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text + "\n")
    with pytest.raises(SweepError) as error:
        load_sweep(path)
    assert message in str(error.value)
    with pytest.raises(SweepError, match="no such file"):
        load_sweep(tmp_path / "missing.yaml")


def test_settings_merge_from_defaults_to_method_to_grid(tmp_path) -> None:
    path = tmp_path / "merge.yaml"
    path.write_text(yaml.safe_dump({
        "defaults": {"threads": 2, "timesteps": 100, "set": {"test_episodes": 4, "algo.hidden": 8}},
        "methods": {"marl": {"timesteps": 200, "set": {"algo.hidden": 16}}},
        "grids": [{"methods": ["marl", "cppo"], "robots": 3, "obstacles": [2, 3], "dynamics": "holonomic",
                   "seeds": [0], "time_limit": 2}]}))
    trials = {t.name: t.settings for t in load_sweep(path).trials}
    assert list(trials) == ["marl_N3_K2_holonomic_s0", "marl_N3_K3_holonomic_s0", "cppo_N3_K2_holonomic_s0",
                            "cppo_N3_K3_holonomic_s0"]
    marl, cppo = trials["marl_N3_K2_holonomic_s0"], trials["cppo_N3_K3_holonomic_s0"]
    assert (marl.threads, marl.timesteps, marl.time_limit, dict(marl.overrides)) == (2, 200, 2.0, {"test_episodes": 4, "algo.hidden": 16})
    assert (cppo.timesteps, dict(cppo.overrides)) == (100, {"test_episodes": 4, "algo.hidden": 8})


# --- running sweeps ----------------------------------------------------------------------------------
@needs_ray
@pytest.mark.slow  # runs real sweeps (subprocesses, Ray): the CI command runs it, the quick subset does not
def test_smoke_sweep_on_a_local_ray_with_two_cpus(ray_smoke: Path) -> None:
    assert_finished(ray_smoke, SMOKE)
    (start_a, end_a), (start_b, end_b) = (attempt(ray_smoke, t) for t in SMOKE)
    assert start_a < end_b and start_b < end_a  # 2 CPUs, 1 thread each: the two trials ran side by side
    latest = load_checkpoint(ray_smoke / SMOKE[0] / "latest", training=True, replay=True)
    assert latest.meta["steps"] == 640 and latest.replay is None  # finished: the replay buffer is dropped
    runs = load_runs([str(ray_smoke / "*")])  # what evaluate.figures.training_curves / training_time read
    assert sorted((r.method, r.seed, int(r.steps[-1])) for r in runs) == [("cppo", 0, 512), ("marl-rvo", 0, 640)]


@needs_ray
@pytest.mark.slow  # runs real sweeps (subprocesses, Ray): the CI command runs it, the quick subset does not
def test_rerunning_a_finished_sweep_skips_every_trial(ray_smoke: Path) -> None:
    before = {t: ((ray_smoke / t / "results.json").stat().st_mtime_ns, (ray_smoke / t / "command.txt").read_text())
              for t in SMOKE}
    result = sweep("smoke", "--out", str(ray_smoke), "--cpus", "2")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "every trial is finished" in result.stdout
    assert {row["status"] for row in summary(ray_smoke).values()} == {"skipped"}
    assert before == {t: ((ray_smoke / t / "results.json").stat().st_mtime_ns, (ray_smoke / t / "command.txt").read_text())
                      for t in SMOKE}


@pytest.mark.slow  # runs real sweeps (subprocesses, Ray): the CI command runs it, the quick subset does not
def test_local_backend_runs_the_grid(local_smoke: Path) -> None:
    assert_finished(local_smoke, SMOKE)
    (start_a, end_a), (start_b, end_b) = (attempt(local_smoke, t) for t in SMOKE)
    assert start_a < end_b and start_b < end_a  # side by side on the 2 CPUs


def test_local_pool_never_runs_more_threads_than_cpus(tmp_path, monkeypatch) -> None:
    from toolkit.sweeps import backends
    from toolkit.sweeps.trial import Outcome

    busy: list[int] = []
    running = {"threads": 0}
    lock = threading.Lock()

    def fake_run(trial: Trial, sweep_out: str, keep_replay: bool = False, cwd: str | None = None) -> Outcome:
        with lock:
            running["threads"] += trial.settings.threads
            busy.append(running["threads"])
        time.sleep(0.2)
        with lock:
            running["threads"] -= trial.settings.threads
        return Outcome(trial.name, "done")

    monkeypatch.setattr(backends, "run_trial", fake_run)
    trials = [Trial("marl", 3, 3, "holonomic", seed, TrialSettings(threads=threads))
              for seed, threads in enumerate([2, 1, 1, 2, 3, 1])]
    pool = backends.LocalBackend(3, tmp_path, False, None)
    with pytest.raises(ValueError, match="threads 4 > --cpus 3"):
        pool.submit([Trial("marl", 3, 3, "holonomic", 9, TrialSettings(threads=4))])
    pool.submit(trials)
    done = []
    while pool.pending():
        done += pool.wait(0.05)
    assert sorted(o.trial for o in done) == sorted(t.name for t in trials)
    assert max(busy) == 3 and all(b <= 3 for b in busy)  # full, never over: no two trials share a core


@needs_ray
@pytest.mark.slow  # runs real sweeps (subprocesses, Ray): the CI command runs it, the quick subset does not
def test_local_backend_and_ray_give_the_same_trial_folders(local_smoke: Path, ray_smoke: Path) -> None:
    def files(folder: Path) -> set[str]:
        return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and "tb" not in p.parts}

    def evaluations(folder: Path) -> list[dict[str, str]]:
        with (folder / "evaluations.csv").open(newline="") as handle:
            return [{k: v for k, v in row.items() if k not in ("wall_time_s", "eval_time_s")} for row in csv.DictReader(handle)]

    for trial in SMOKE:
        a, b = local_smoke / trial, ray_smoke / trial
        assert files(a) == files(b)
        assert (a / "config.yaml").read_text() == (b / "config.yaml").read_text()
        assert evaluations(a) == evaluations(b)  # same seeds, one thread: the same training
        assert (a / "best" / "model.pt").read_bytes() == (b / "best" / "model.pt").read_bytes()


LONG = """
defaults: {threads: 1, num_envs: 8, eval_episodes: 4, eval_every: 400,
           set: {test_episodes: 4, select_episodes: 4, world.episode_length: 20, checkpoint_every: 400, algo.hidden: 16,
                 algo.batch_size: 32, algo.learning_starts: 64, algo.buffer_size: 10000, algo.save_replay: true}}
grids:
  - {methods: marl-rvo, robots: 3, obstacles: 3, dynamics: holonomic, seeds: 0, timesteps: 4000}
  - {methods: marl-rvo, robots: 3, obstacles: 3, dynamics: holonomic, seeds: 1, timesteps: 320, eval_every: 160}
"""


@needs_ray
@pytest.mark.slow  # runs real sweeps (subprocesses, Ray): the CI command runs it, the quick subset does not
def test_an_interrupted_sweep_saves_every_trial_and_resumes(tmp_path) -> None:
    (tmp_path / "long.yaml").write_text(LONG)
    out = tmp_path / "out"
    first, second = "marl-rvo_N3_K3_holonomic_s0", "marl-rvo_N3_K3_holonomic_s1"
    command = [sys.executable, "-m", "toolkit.sweep", str(tmp_path / "long.yaml"), "--out", str(out), "--cpus", "1",
               "--refresh", "0.5"]
    driver = subprocess.Popen(command, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # even under nohup &
    try:
        deadline = time.monotonic() + 300  # a hang guard, generous: Ray and the trial start slowly on a loaded machine
        while not (out / first / "latest" / "meta.json").is_file():  # mid-way: after its first checkpoint
            assert driver.poll() is None and time.monotonic() < deadline, "the trial never saved a checkpoint"
            time.sleep(0.2)
        driver.send_signal(signal.SIGINT)  # Ctrl-C
        output, _ = driver.communicate(timeout=180)  # Ray shuts down slowly on a loaded machine
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == sweep_cli.INTERRUPTED, output
    rows = summary(out)
    assert rows[first]["status"] == "interrupted" and rows[second]["status"] == "not started", output
    assert not (out / first / "results.json").exists() and not (out / second).exists()
    saved = load_checkpoint(out / first / "latest", training=True, replay=True)
    # stopped mid-way with its replay buffer (4,000 steps leave room for a slow signal: CI once ran 1,200 past it)
    assert 400 <= saved.meta["steps"] < 4000 and saved.replay is not None
    assert saved.replay["obs"].shape[0] == saved.meta["steps"]

    result = sweep(str(tmp_path / "long.yaml"), "--out", str(out), "--cpus", "2", timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert_finished(out, [first, second])
    commands = (out / first / "command.txt").read_text().splitlines()
    assert commands[1] == "# resumed" and commands[2].endswith("--resume") and len(commands) == 3
    assert f"resumed {out / first} at step {saved.meta['steps']}" in (out / first / "train.log").read_text()
    steps = [int(s) for s in load_runs([str(out / first)])[0].steps]
    assert steps == list(range(400, 4001, 400))  # every validation once, before and after the resume


@needs_ray
@pytest.mark.slow  # runs real sweeps (subprocesses, Ray): the CI command runs it, the quick subset does not
def test_sweep_through_the_address_of_a_running_ray_head(tmp_path, local_smoke: Path) -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths must stay under 107 characters
    ray = str(Path(sys.executable).with_name("ray"))
    head = subprocess.Popen([ray, "start", "--head", "--port", str(port), "--node-ip-address", "127.0.0.1",
                             "--num-cpus", "2", "--temp-dir", temp, "--include-dashboard", "false", "--block"],
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        log = []
        for line in head.stdout:  # ready once it blocks
            log.append(line)
            if "--block" in line or "will now block" in line:
                break
        assert head.poll() is None, "".join(log)
        out = tmp_path / "cluster"
        result = sweep("smoke", "--out", str(out), "--address", f"127.0.0.1:{port}")
        assert result.returncode == 0, result.stdout + result.stderr
        assert f"Ray cluster at 127.0.0.1:{port}, 2 CPUs" in result.stdout
        assert_finished(out, SMOKE)
        for trial in SMOKE:  # the cluster trained the same runs as this machine's pool
            assert (out / trial / "evaluations.csv").read_text().count("\n") == \
                (local_smoke / trial / "evaluations.csv").read_text().count("\n")
            assert (out / trial / "best" / "model.pt").read_bytes() == (local_smoke / trial / "best" / "model.pt").read_bytes()
    finally:  # stop this head only (by its process; `ray stop` would stop every Ray on the machine)
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        shutil.rmtree(temp, ignore_errors=True)


def test_without_ray_the_sweep_says_how_to_install_it(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(SystemExit) as error:
        sweep_cli.main(["smoke", "--out", str(tmp_path / "out")])
    assert "pip install -e '.[cluster]'" in str(error.value) and "--backend local" in str(error.value)


def test_cli_refuses_bad_flags(capsys) -> None:
    for argv, message in ((["smoke", "--cpus", "0"], "--cpus must be >= 1"),
                          (["smoke", "--backend", "local", "--address", "auto"], "does not apply to --backend local"),
                          (["smoke", "--address", "auto", "--cpus", "1"], "--cpus caps the local Ray")):
        with pytest.raises(SystemExit):
            sweep_cli.main(argv)
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit, match="matches none"):
        sweep_cli.main(["smoke", "--only", "dqn_*", "--dry-run"])


# --- honest training curves --------------------------------------------------------------------------
def run(method: str, seed: int, steps: list[int], success: list[float]) -> TrainingRun:
    s = np.array(steps, dtype=np.int64)
    return TrainingRun(path=Path(f"{method}_s{seed}"), method=method, robots=3, obstacles=3, dynamics="holonomic",
                       seed=seed, steps=s, wall_time_s=s / 1000.0, success_rate=np.array(success, dtype=float),
                       mean_return=-100 + 10 * np.array(success, dtype=float))


def test_a_curve_never_claims_more_seeds_than_reach_a_point(tmp_path, monkeypatch) -> None:
    long = run("marl-rvo", 0, [250_000, 500_000, 750_000, 1_000_000, 2_000_000, 3_000_000], [0, .1, .2, .3, .6, .9])
    short = [run("marl-rvo", s, [250_000, 500_000, 750_000, 1_000_000], [0, .2, .1, .5]) for s in (1, 2)]
    full = [run("cppo", s, [500_000, 1_000_000], [0, 0.01 * s]) for s in range(3)]
    groups = {(3, 3, "holonomic"): {"cppo": full, "marl-rvo": [long, *short]}}
    figures = []
    monkeypatch.setattr(training_curves, "save_figure", lambda figure, path: figures.append(figure) or path)
    training_curves.plot_metric(tmp_path / "x.png", training_curves.curve_table(groups), groups, 3, "holonomic",
                                "success_rate")
    ax = figures[0].axes[0]
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["cppo (3 seeds)", "marl-rvo (seeds: 3 to 1M, 1 to 3M)"]
    bands = {tuple(float(x) for x in c.get_facecolor()[0][:3]): np.concatenate([p.vertices[:, 0] for p in c.get_paths()])
             for c in ax.collections}
    colours = {line.get_label(): line.get_color() for line in ax.get_lines()}
    from matplotlib.colors import to_rgb

    marl_band = bands[to_rgb(colours[labels[1]])]
    assert marl_band.max() == pytest.approx(1.0) and marl_band.min() == pytest.approx(0.25)  # stops at 1M
    assert bands[to_rgb(colours[labels[0]])].max() == pytest.approx(1.0)
    dashed = [line for line in ax.get_lines() if line.get_linestyle() != "-"]
    assert len(dashed) == 1 and dashed[0].get_xdata().max() == pytest.approx(3.0)  # the 1-seed stretch, dashed
    training_curves.plt.close(figures[0])


def test_seed_label_reads_the_count_of_every_stretch() -> None:
    steps = np.array([1e5, 2e5, 3e5, 4e5])
    assert training_curves.seed_label("m", 2, steps, np.array([2, 2, 2, 2])) == "m (2 seeds)"
    assert training_curves.seed_label("m", 1, steps, np.array([1, 1, 1, 1])) == "m (1 seed)"
    assert training_curves.seed_label("m", 2, steps, np.array([1, 2, 2, 1])) == "m (seeds: 1 to 0.1M, 2 to 0.3M, 1 to 0.4M)"
    assert training_curves.seed_segments(steps, np.array([3, 3, 1, 1])) == [(3, 1e5, 2e5), (1, 3e5, 4e5)]
