"""``python -m evaluate.bench``: speed and memory of the toolkit, side by side with its peers.

Every figure is measured in this run, on this machine; targets are ratios against a peer measured
in the same run (``--peers``, needs the ``bench`` extra: mpe2, VMAS and pyrvo).
Sections are plain functions registered in ``SECTIONS``; later work adds keys by adding a section.

JSON shape (stable across versions; sections add keys)::

    {"single_env": {"N3_K3": {"none": STEPS_PER_S, "sigmoid": ..., "min": ...}, "N5_K4": {...}},
     "batched_B1024": {same shape}, "safety_us_per_robot_step": {"N3_K3": {"sigmoid": US, "min": US}, ...},
     "peak_rss_mb_B1024": MB, "peers": {"mpe2_simple_spread_N3": STEPS_PER_S,
     "vmas_navigation_N3_B1024": STEPS_PER_S}, "ratios": {"single_min_vs_mpe2": X,
     "batched_none_vs_vmas": X, "batched_min_vs_vmas": X, "orca_B1024_time_vs_rvo2_N3": X, ...},
     "orca_us_per_robot_step": {"N3": {"B1": US, "B1024": US}, "N5": ..., "N10": ...},
     "gap_planning_ms": {"lattice": {"N3": MS, "N5": ..., "N10": ...}, "ompl": {...}},
     "maddpg_updates_per_s": {"N3": {"paper": UPS, "yaml": UPS, "shipped": UPS, "set": UPS}, "N5": ...},
     "maddpg_training_env_steps_per_s": {"N3_K3": {"yaml": STEPS_PER_S, "shipped": STEPS_PER_S}, "N5_K3": ...},
     "rvo2_us_per_agent_step": {"N3": US, ...}}   (the last one with --peers)

The ``--json`` file also records ``"machine"`` (CPU model, cores, Python and library versions): peer speeds
vary a lot between CPU models, only ratios from one run mean anything.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from envs.config import SAFETY_MODES, WorldConfig
from envs.world import World

SIZES: dict[str, tuple[int, int]] = {"N3_K3": (3, 3), "N5_K4": (5, 4)}
BATCH = 1024


def _time_loop(step: Callable[[int], Any], seconds: float, min_steps: int = 20) -> float:
    """Steps per second of ``step(i)``, run for at least ``seconds`` and ``min_steps`` calls."""
    step(0)  # warm-up
    count, start = 0, time.perf_counter()
    while count < min_steps or time.perf_counter() - start < seconds:
        step(count)
        count += 1
    return count / (time.perf_counter() - start)


def single_env(seconds: float) -> dict[str, dict[str, float]]:
    """PettingZoo ``ParallelEnv`` steps/s (one environment, random actions, resets included)."""
    import envs

    out: dict[str, dict[str, float]] = {}
    for key, (robots, obstacles) in SIZES.items():
        out[key] = {}
        for safety in SAFETY_MODES:
            env = envs.parallel_env(robots=robots, obstacles=obstacles, safety=safety)
            env.reset(seed=0)
            rng = np.random.default_rng(0)
            table = rng.uniform(-1, 1, (512, robots, env.action_space(env.possible_agents[0]).shape[0])).astype(np.float32)
            agents = list(env.possible_agents)

            def step(i: int) -> None:
                if not env.agents:
                    env.reset()
                row = table[i % len(table)]
                env.step({agent: row[n] for n, agent in enumerate(agents)})

            out[key][safety] = _time_loop(step, seconds)
    return out


def _batched_world(robots: int, obstacles: int, safety: str) -> tuple[World, Callable[[int], Any]]:
    world = World(WorldConfig(robots=robots, obstacles=obstacles, safety=safety), num_envs=BATCH, seed=0)
    world.reset()
    table = np.random.default_rng(0).uniform(-1, 1, (16, BATCH, robots, world.action_dim))

    def step(i: int) -> None:
        result = world.step(table[i % len(table)])
        done = np.flatnonzero(result.terminated | result.truncated)
        if done.size:
            world.reset(env_ids=done)

    return world, step


def batched(seconds: float) -> dict[str, dict[str, float]]:
    """Env-steps/s of the batched world at B = 1024 (steps/s x 1024), auto-reset of finished envs included."""
    out: dict[str, dict[str, float]] = {}
    for key, (robots, obstacles) in SIZES.items():
        out[key] = {safety: BATCH * _time_loop(_batched_world(robots, obstacles, safety)[1], seconds)
                    for safety in SAFETY_MODES}
    return out


def safety_layer(seconds: float) -> dict[str, dict[str, float]]:
    """Microseconds per robot-step of the safety layer alone (projection + braking) at B = 1024."""
    out: dict[str, dict[str, float]] = {}
    for key, (robots, obstacles) in SIZES.items():
        out[key] = {}
        for safety in ("sigmoid", "min"):
            world, step = _batched_world(robots, obstacles, safety)
            for i in range(30):  # reach a typical mid-episode state
                step(i)
            command = world.dynamics.command(world.headings, world.angular_velocities,
                                             np.random.default_rng(1).uniform(-1, 1, (BATCH, robots, world.action_dim)),
                                             np.zeros((BATCH, robots, world.action_dim)), world.velocities)

            def apply(_: int) -> None:
                world.safety.apply(world.positions, world.velocities, command.velocity, command.direction,
                                   world.obstacle_centres, world.obstacle_radii)

            out[key][safety] = 1e6 / (_time_loop(apply, seconds) * BATCH * robots)
    return out


def peak_rss_mb(seconds: float) -> float:
    """Peak resident memory (MB) of a fresh process that builds and steps a B = 1024 world (N=3, K=3, min)."""
    code = ("import time, resource; from evaluate.bench import _batched_world; w, step = _batched_world(3, 3, 'min'); "
            f"t = time.perf_counter()\nwhile time.perf_counter() - t < {seconds}: step(0)\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    output = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(output.stdout.strip().splitlines()[-1]) / 1024.0


SIMPLE_SPREAD = ("mpe2.simple_spread_v4", "mpe2.simple_spread_v3")  # mpe2 >= 1.2 renamed v3 to v4 (same API)


def simple_spread() -> Any:
    """mpe2's ``simple_spread`` module under whichever name the installed mpe2 has (``SIMPLE_SPREAD`` order)."""
    import importlib

    for name in SIMPLE_SPREAD:
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name not in (name, "mpe2"):
                raise  # a missing dependency of mpe2 itself, not a missing name
            if error.name == "mpe2":
                raise ModuleNotFoundError("--peers needs mpe2 (pip install -e '.[bench]')", name="mpe2") from None
    raise ModuleNotFoundError(f"mpe2 has none of {list(SIMPLE_SPREAD)}; this code knows mpe2 1.0 to 1.2", name="mpe2")


def peers(seconds: float) -> dict[str, float]:
    """The peers, measured the same way: mpe2 simple_spread (N=3, continuous, one env) and VMAS navigation."""
    env = simple_spread().parallel_env(N=3, continuous_actions=True)
    env.reset(seed=0)
    agents = list(env.possible_agents)
    table = np.random.default_rng(0).uniform(0, 1, (512, len(agents), 5)).astype(np.float32)

    def mpe_step(i: int) -> None:
        if not env.agents:
            env.reset()
        row = table[i % len(table)]
        env.step({agent: row[n] for n, agent in enumerate(agents)})

    result = {"mpe2_simple_spread_N3": _time_loop(mpe_step, seconds)}

    import torch
    import vmas

    vmas_env = vmas.make_env("navigation", num_envs=BATCH, device="cpu", continuous_actions=True, n_agents=3, seed=0)
    vmas_env.reset()
    generator = torch.Generator().manual_seed(0)
    actions = [[torch.rand(BATCH, 2, generator=generator) * 2 - 1 for _ in vmas_env.agents] for _ in range(16)]

    def vmas_step(i: int) -> None:
        _, _, dones, _ = vmas_env.step(actions[i % len(actions)])
        for index in torch.nonzero(dones).flatten().tolist():
            vmas_env.reset_at(index)

    result["vmas_navigation_N3_B1024"] = BATCH * _time_loop(vmas_step, seconds)
    return result


PLANNER_SIZES = (3, 5, 10)


def orca(seconds: float) -> dict[str, dict[str, float]]:
    """ORCA microseconds per robot-step at N = 3, 5, 10 for B = 1 and B = 1024 (obstacle-free scenes)."""
    from evaluate.bench_planners import orca_us_per_robot_step

    return {f"N{n}": {f"B{b}": orca_us_per_robot_step(n, b, seconds) for b in (1, BATCH)} for n in PLANNER_SIZES}


def gap(seconds: float) -> dict[str, dict[str, float]]:
    """Median GAP planning milliseconds at N = 3, 5, 10 (3 obstacles) for each path back-end."""
    from evaluate.bench_planners import gap_planning_ms

    repeats = max(5, int(10 * seconds))
    return {backend: {f"N{n}": gap_planning_ms(n, backend, repeats) for n in PLANNER_SIZES}
            for backend in ("lattice", "ompl")}


# The flags the shipped unicycle marl-rvo checkpoints were trained with on top of the YAML (their command.txt);
# the shipped holonomic ones (N = 3, 4, 5) add the set critic (``set_critic`` below).
SHIPPED_MADDPG_FLAGS = {"critic": "team", "n_step": 3}


def maddpg_variants() -> dict[str, Any]:
    """The MADDPG configurations the speed sections measure.

    ``paper``: the paper's network (2-layer MLPs, hidden 128, one per robot, batch 1024); ``yaml``: the
    ``marl-rvo`` YAML's defaults (one shared MLP with a robot one-hot, hidden 64, batch 256, per-robot
    critics); ``shipped``: the YAML with the shipped unicycle checkpoints' flags (one team critic, 3-step targets);
    ``set``: the shipped flags with the size-agnostic set networks at hidden 32 (the set-network runs');
    ``set_critic``: the shipped flags with the set critic beside the MLP actors (``critic: set``, the network of
    every shipped holonomic checkpoint: N = 4 and 5 since sessions 27-28, N = 3 since sessions 29-30).
    """
    from toolkit.maddpg import MADDPGConfig
    from toolkit.train import load_config

    yaml = load_config("marl-rvo")["algo"]
    shipped = {**yaml, **SHIPPED_MADDPG_FLAGS}
    return {"paper": MADDPGConfig(hidden=128, batch_size=1024),
            "yaml": MADDPGConfig.from_dict(yaml),
            "shipped": MADDPGConfig.from_dict(shipped),
            "set": MADDPGConfig.from_dict({**shipped, "network": "set", "hidden": 32}),
            "set_critic": MADDPGConfig.from_dict({**shipped, "critic": "set"})}


def maddpg_updates(seconds: float) -> dict[str, dict[str, float]]:
    """MADDPG update rounds per second (critics + actors + targets) of each of ``maddpg_variants``, N = 3 and 5,
    one torch thread, random data in the buffer (K = 3)."""
    from evaluate.bench_maddpg import measure_update_speed

    variants = maddpg_variants()
    return {f"N{n}": {name: measure_update_speed(n, 3, seconds=seconds, config=config)["updates_per_s"]
                      for name, config in variants.items()} for n in (3, 5)}


def maddpg_training(seconds: float) -> dict[str, dict[str, float]]:
    """Training env-steps/s of MARL+RVO (sigmoid world, updates running) with the ``yaml``, ``shipped`` and
    ``set_critic`` configurations of ``maddpg_variants``."""
    from evaluate.bench_maddpg import measure_training_speed

    variants = {name: config for name, config in maddpg_variants().items() if name in ("yaml", "shipped", "set_critic")}
    return {f"N{n}_K3": {name: measure_training_speed(n, 3, "sigmoid", seconds=seconds, config=config)["env_steps_per_s"]
                         for name, config in variants.items()} for n in (3, 5)}


def rvo2_peer(seconds: float) -> dict[str, float]:
    """RVO2 (pyrvo) microseconds per agent-step on the same scenes as ``orca``."""
    from evaluate.bench_planners import rvo2_us_per_agent_step

    return {f"N{n}": rvo2_us_per_agent_step(n, seconds) for n in PLANNER_SIZES}


SECTIONS: dict[str, Callable[[float], Any]] = {
    "single_env": single_env,
    "batched_B1024": batched,
    "safety_us_per_robot_step": safety_layer,
    "peak_rss_mb_B1024": peak_rss_mb,
    "orca_us_per_robot_step": orca,
    "gap_planning_ms": gap,
    "maddpg_updates_per_s": maddpg_updates,
    "maddpg_training_env_steps_per_s": maddpg_training,
}
PEER_SECTIONS: dict[str, Callable[[float], Any]] = {"peers": peers, "rvo2_us_per_agent_step": rvo2_peer}


def ratios(results: dict[str, Any]) -> dict[str, float]:
    """The target ratios from whatever sections ran: throughput ours / peer, ORCA time ours / RVO2."""
    out: dict[str, float] = {}
    p = results.get("peers", {})
    if p and "single_env" in results:
        out["single_min_vs_mpe2"] = results["single_env"]["N3_K3"]["min"] / p["mpe2_simple_spread_N3"]
    if p and "batched_B1024" in results:
        vmas_rate = p["vmas_navigation_N3_B1024"]
        out["batched_none_vs_vmas"] = results["batched_B1024"]["N3_K3"]["none"] / vmas_rate
        out["batched_min_vs_vmas"] = results["batched_B1024"]["N3_K3"]["min"] / vmas_rate
    if "rvo2_us_per_agent_step" in results and "orca_us_per_robot_step" in results:
        for n in PLANNER_SIZES:
            out[f"orca_B1024_time_vs_rvo2_N{n}"] = (results["orca_us_per_robot_step"][f"N{n}"][f"B{BATCH}"]
                                                   / results["rvo2_us_per_agent_step"][f"N{n}"])
    return out


def _print_table(results: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="evaluate.bench")
    table.add_column("measure")
    table.add_column("value", justify="right")

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, inner in value.items():
                walk(f"{prefix}.{key}" if prefix else key, inner)
        else:
            table.add_row(prefix, f"{value:,.3f}" if isinstance(value, float) else str(value))

    walk("", results)
    Console().print(table)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.bench`` (every option's help names its default)."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.bench",
        description="Measure the speed and memory of the toolkit on this machine, side by side with its peers "
                    "measured in the same run.")
    parser.add_argument("--peers", action="store_true", help=(
        "Also measure the peers (mpe2, VMAS and RVO2, from the bench extra) in this run and the ratios against "
        "them. Default: the toolkit alone."))
    parser.add_argument("--json", type=Path, default=None, help=(
        "Write the results, with the machine they were measured on, as JSON to this file. Default: no file."))
    parser.add_argument("--seconds", type=float, default=2.0, help=(
        "Measuring time per figure, in seconds. Default: 2."))
    parser.add_argument("--only", default=None, help=(
        f"Comma-separated sections to run, of {', '.join(sorted(SECTIONS))}. Default: all of them."))
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.seconds <= 0:
        parser.error("--seconds must be > 0")
    sections = dict(SECTIONS)
    if args.only:
        unknown = set(args.only.split(",")) - set(sections)
        if unknown:
            parser.error(f"unknown section(s) {sorted(unknown)}; valid: {sorted(sections)}")
        sections = {k: v for k, v in sections.items() if k in args.only.split(",")}
    if args.peers:
        sections.update(PEER_SECTIONS)
    from tqdm import tqdm

    results: dict[str, Any] = {}
    for name, section in tqdm(sections.items(), desc="bench", unit="section"):
        results[name] = section(args.seconds)
    if args.peers:
        results["ratios"] = ratios(results)
    _print_table(results)
    if args.json:
        from toolkit.checkpoint import machine_info

        args.json.write_text(json.dumps({**results, "machine": machine_info()}, indent=2))  # the CPU behind the numbers
    return results


if __name__ == "__main__":
    main()
