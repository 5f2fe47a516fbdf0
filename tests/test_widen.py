"""Widened MLP warm starts (toolkit/widen.py): the child computes the parent's function on what they share."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs.observation import GOAL_FEATURES, OBSTACLE_FEATURES, OWN_FEATURES, ROBOT_FEATURES, observation_size
from toolkit.maddpg import MADDPG, MADDPGConfig
from toolkit.widen import widen_mlp_state

ACTION_DIM = 3


def _agent(robots: int, obstacles: int, seed: int, critic: str = "team") -> MADDPG:
    torch.manual_seed(seed)
    config = MADDPGConfig(critic=critic, hidden=16, share_parameters=True)
    return MADDPG(robots, observation_size(robots, obstacles), ACTION_DIM, config)


def _meta(robots: int, obstacles: int, critic: str = "team") -> dict:
    return {"world": {"robots": robots, "obstacles": obstacles}, "action_dim": ACTION_DIM,
            "algo": MADDPGConfig(critic=critic, hidden=16, share_parameters=True).to_dict()}


def _project(obs: torch.Tensor, child: tuple[int, int], parent: tuple[int, int]) -> torch.Tensor:
    """A child observation ``(b, N_c, obs_c)`` in the parent's layout ``(b, min(N_c, N_p), obs_p)``: the
    features they share, and zeros (unsensed) in every slot the child does not have."""
    (n_c, k_c), (n_p, k_p) = child, parent
    robots_c, obstacles_c = OWN_FEATURES + GOAL_FEATURES * n_c, observation_size(n_c, 0)
    zeros = lambda width: torch.zeros(*obs.shape[:-1], width)  # noqa: E731
    parts = [obs[..., :OWN_FEATURES]]
    for start, width, have, want in ((OWN_FEATURES, GOAL_FEATURES, n_c, n_p), (robots_c, ROBOT_FEATURES, n_c - 1, n_p - 1),
                                     (obstacles_c, OBSTACLE_FEATURES, k_c, k_p)):
        shared = min(have, want)
        parts += [obs[..., start:start + width * shared], zeros(width * (want - shared))]
    return torch.cat(parts, dim=-1)[:, :n_p]


@pytest.mark.parametrize("parent, child", [((3, 3), (4, 3)), ((1, 3), (3, 3)), ((3, 4), (4, 2))])
def test_a_widened_child_computes_the_parents_function_on_what_they_share(parent, child) -> None:
    big = _agent(*parent, seed=0)
    with torch.no_grad():  # targets that differ from the online networks, to see that they are mapped too
        for tensor in list(big.target_actors.parameters()) + list(big.target_critics.parameters()):
            tensor.add_(0.1 * torch.randn(tensor.shape, generator=torch.Generator().manual_seed(tensor.numel())))
    state = widen_mlp_state(big.state_dict(), _meta(*parent), child, _meta(*child)["algo"], ACTION_DIM)
    small = _agent(*child, seed=1)
    small.load_state_dict(state)
    generator = torch.Generator().manual_seed(2)
    obs = torch.randn(5, child[0], observation_size(*child), generator=generator)
    actions = torch.rand(5, child[0], ACTION_DIM, generator=generator) * 2 - 1
    with torch.no_grad():
        child_actions, _ = small.actors(obs)
        parent_actions, _ = big.actors(_project(obs, child, parent))
        shared = min(parent[0], child[0])
        torch.testing.assert_close(child_actions[:, :shared], parent_actions[:, :shared])
        # the team critic reads the parent's robots only, through their shared features
        q_child = small.critics(obs, actions)
        q_parent = big.critics(_project(obs, child, parent), actions[:, :parent[0]])
        if child[0] >= parent[0]:
            torch.testing.assert_close(q_child, q_parent)
            torch.testing.assert_close(small.target_critics(obs, actions),
                                       big.target_critics(_project(obs, child, parent), actions[:, :parent[0]]))
        torch.testing.assert_close(small.target_actors(obs)[0][:, :shared],
                                   big.target_actors(_project(obs, child, parent))[0][:, :shared])


def test_a_new_robot_starts_as_the_mean_of_the_parents_robots() -> None:
    # N_p = 3: the fourth robot acts as the parent does with the one-hot input (1/3, 1/3, 1/3)
    parent_agent = _agent(3, 3, seed=0)
    state = widen_mlp_state(parent_agent.state_dict(), _meta(3, 3), (4, 3), _meta(4, 3)["algo"], ACTION_DIM)
    child = _agent(4, 3, seed=1)
    child.load_state_dict(state)
    obs = torch.randn(4, 4, observation_size(4, 3), generator=torch.Generator().manual_seed(4))
    with torch.no_grad():
        parent_input = torch.cat([_project(obs[:, 3:4], (4, 3), (3, 3)), torch.full((4, 1, 3), 1.0 / 3.0)], dim=-1)
        torch.testing.assert_close(child.actors(obs)[0][:, 3], torch.tanh(parent_agent.actors.nets[0](parent_input))[:, 0])
    parent_agent = _agent(1, 3, seed=0)  # N_p = 1: the one-hot is a constant, so every child robot is the parent
    state = widen_mlp_state(parent_agent.state_dict(), _meta(1, 3), (3, 3), _meta(3, 3)["algo"], ACTION_DIM)
    child = _agent(3, 3, seed=1)
    child.load_state_dict(state)
    obs = torch.randn(4, 3, observation_size(3, 3), generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        actions, _ = child.actors(obs)
        for n in range(3):
            torch.testing.assert_close(actions[:, n], parent_agent.actors(_project(obs[:, n:n + 1], (3, 3), (1, 3)))[0][:, 0])


def test_the_set_critic_carries_over_unchanged_while_the_mlp_actor_is_widened() -> None:
    big = _agent(3, 3, seed=0, critic="set")
    state = widen_mlp_state(big.state_dict(), _meta(3, 3, "set"), (5, 3), _meta(5, 3, "set")["algo"], ACTION_DIM)
    small = _agent(5, 3, seed=1, critic="set")
    small.load_state_dict(state)
    generator = torch.Generator().manual_seed(2)
    obs = torch.randn(5, 5, observation_size(5, 3), generator=generator)
    actions = torch.rand(5, 5, ACTION_DIM, generator=generator) * 2 - 1
    with torch.no_grad():  # the same weights read the five-robot team; the actor computes the parent's function
        torch.testing.assert_close(small.critics(obs, actions), big.critics(obs, actions))
        torch.testing.assert_close(small.actors(obs)[0][:, :3], big.actors(_project(obs, (5, 3), (3, 3)))[0])
    with pytest.raises(ValueError, match="critic"):  # a team MLP critic cannot become a set critic
        widen_mlp_state(_agent(3, 3, seed=0).state_dict(), _meta(3, 3), (5, 3), _meta(5, 3, "set")["algo"], ACTION_DIM)


@pytest.mark.parametrize("change, match", [({"critic": "per_robot"}, "critic"), ({"network": "set"}, "network"),
                                            ({"hidden": 32}, "hidden"), ({"frame": "body"}, "frame")])
def test_networks_the_map_does_not_cover_are_refused_by_name(change, match) -> None:
    meta = _meta(3, 3)
    meta["algo"] = {**meta["algo"], **change}
    with pytest.raises(ValueError, match=match):
        widen_mlp_state(_agent(3, 3, seed=0).state_dict(), meta, (4, 3), _meta(4, 3)["algo"], ACTION_DIM)
    with pytest.raises(ValueError, match="action components"):
        widen_mlp_state(_agent(3, 3, seed=0).state_dict(), _meta(3, 3), (4, 3), _meta(4, 3)["algo"], 2)


@pytest.mark.slow
def test_an_mlp_run_warm_starts_from_a_smaller_team_through_the_cli(tmp_path) -> None:
    from tests.test_maddpg import TINY_CLI
    from toolkit import train
    from toolkit.checkpoint import load_checkpoint

    assert train.main(["marl-rvo", "--robots", "1", "--obstacles", "2", "--out", str(tmp_path / "n1"), *TINY_CLI,
                       "--set", "critic=team"]) == 0
    parent = load_checkpoint(tmp_path / "n1" / "latest")
    assert train.main(["marl-rvo", "--robots", "3", "--obstacles", "3", "--init-from", str(tmp_path / "n1" / "latest"),
                       "--out", str(tmp_path / "n3"), *TINY_CLI, "--set", "critic=team",
                       "--set", "batch_size=100000"]) == 0  # no update runs: the child is exactly the widened parent
    child = load_checkpoint(tmp_path / "n3" / "latest")
    assert child.meta["parent"]["key"] == "N1_K2_holonomic"
    hidden = parent.model["actors.nets.0.2.weight"]
    assert torch.equal(child.model["actors.nets.0.2.weight"], hidden)
    first = child.model["actors.nets.0.0.weight"]
    assert first.shape[1] == observation_size(3, 3) + 3
    obstacle_3 = observation_size(3, 2)  # the third obstacle slot: never seen by the parent, weight 0
    assert torch.count_nonzero(first[:, obstacle_3:obstacle_3 + OBSTACLE_FEATURES]) == 0
    np.testing.assert_array_equal(first[:, :OWN_FEATURES].numpy(), parent.model["actors.nets.0.0.weight"][:, :OWN_FEATURES].numpy())
