"""C-PPO: one centralized Stable-Baselines3 PPO controller for the whole team (the paper's baseline).

The controller sees the concatenated observations of all robots and outputs one diagonal Gaussian over
the joint action (``BatchedVecEnv``: observations ``(B, N * obs_dim)``, actions ``(B, N * action_dim)``).
Like MARL+RVO it trains with the velocity-obstacle backup in the loop (world safety ``"sigmoid"``) and
runs with the ``"min"`` projection; the paper reports that it does not converge to a covering policy.

Hyperparameters live in ``toolkit/configs/cppo.yaml`` (``CPPOConfig``). Checkpoints store the SB3
policy's ``state_dict()`` (and its optimizer state for resuming) through ``toolkit/checkpoint.py``;
the policy is rebuilt from the config (``build_policy``), never from SB3's pickled zip files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping

import gymnasium
import numpy as np
import torch

from envs.config import WorldConfig
from envs.vec_env import BatchedVecEnv
from toolkit.dataclass_io import DictConfig
from toolkit.rewards import TrainingSignal

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


@dataclass
class CPPOConfig(DictConfig):
    """PPO hyperparameters (SB3 names) plus the network and batch sizes."""

    label: ClassVar[str] = "C-PPO"

    learning_rate: float = 3e-4
    n_steps: int = 256  # per environment per rollout (rollout = n_steps * num_envs transitions)
    batch_size: int = 1024
    n_epochs: int = 10
    gamma: float = 0.95  # the paper's discount
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    normalize_advantage: bool = True
    net_arch: list[int] = field(default_factory=lambda: [256, 256])  # pi and vf, separate networks
    activation: str = "tanh"
    log_std_init: float = -0.5
    ortho_init: bool = True
    num_envs: int = 32
    torch_threads: int = 1
    seed: int = 0
    # training signal added to the world's team reward (toolkit/rewards.py), the same keys as MADDPG's
    reward_signal: str = "nearest"
    shaping_weight: float = 0.0
    dense_weight: float = 0.0
    shaping_precision: float = 0.0

    def __post_init__(self) -> None:
        self.training_signal  # validates reward_signal
        for name in ("shaping_weight", "dense_weight", "shaping_precision"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation: unknown {self.activation!r}; valid: {sorted(ACTIVATIONS)}")
        for name in ("n_steps", "batch_size", "n_epochs", "num_envs", "torch_threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name}: must be an int >= 1, got {value!r}")
        if not self.net_arch or not all(isinstance(h, int) and h > 0 for h in self.net_arch):
            raise ValueError(f"net_arch: expected a list of positive ints, got {self.net_arch!r}")


    @property
    def training_signal(self) -> TrainingSignal:
        """One team reward (C-PPO is centralized), so only the team terms: no per-robot split."""
        return TrainingSignal(self.reward_signal, self.shaping_weight, self.dense_weight, self.shaping_precision,
                              False, self.gamma)

    def policy_kwargs(self) -> dict[str, Any]:
        return {"net_arch": {"pi": list(self.net_arch), "vf": list(self.net_arch)},
                "activation_fn": ACTIVATIONS[self.activation], "log_std_init": self.log_std_init,
                "ortho_init": self.ortho_init}

    def ppo_kwargs(self) -> dict[str, Any]:
        names = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
                 "ent_coef", "vf_coef", "max_grad_norm", "target_kl", "normalize_advantage")
        return {name: getattr(self, name) for name in names}


def build_policy(obs_size: int, action_size: int, config: CPPOConfig | Mapping[str, Any]):
    """An SB3 ``ActorCriticPolicy`` with the architecture of ``config`` (for loading checkpoints)."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    if not isinstance(config, CPPOConfig):
        config = CPPOConfig.from_dict(config)
    observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (obs_size,), np.float32)
    action_space = gymnasium.spaces.Box(-1.0, 1.0, (action_size,), np.float32)
    return ActorCriticPolicy(observation_space, action_space, lambda _: config.learning_rate, **config.policy_kwargs())


class SignalVecEnv(BatchedVecEnv):
    """``BatchedVecEnv`` whose rewards carry a ``TrainingSignal`` (shaping / dense terms of ``toolkit/rewards.py``)."""

    def __init__(self, signal: TrainingSignal, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.signal = signal
        self._before: np.ndarray | None = None

    def step_async(self, actions: np.ndarray) -> None:
        self._before = self.signal.before(self.world)
        super().step_async(actions)

    def training_rewards(self, result: Any) -> np.ndarray:
        return self.signal.rewards(self.world, result.rewards, result.terminated, self._before)


class CPPOTrainer:
    """SB3 PPO on ``BatchedVecEnv``, a ``toolkit.train.Trainer``.

    ``learn(total_timesteps, hook)`` calls ``hook(self)`` after every vectorized step (``steps`` =
    ``model.num_timesteps``); finished training episodes are appended to ``finished``.
    """

    def __init__(self, config: CPPOConfig, world_config: WorldConfig) -> None:
        from stable_baselines3 import PPO

        self.config, self.world_config = config, world_config
        torch.set_num_threads(config.torch_threads)
        self.env = SignalVecEnv(config.training_signal, num_envs=config.num_envs, config=world_config)
        self.model = PPO("MlpPolicy", self.env, policy_kwargs=config.policy_kwargs(), seed=config.seed,
                         device="cpu", verbose=0, **config.ppo_kwargs())
        self.robots, self.obs_dim, self.action_dim = world_config.robots, self.env.world.obs_dim, self.env.world.action_dim
        self.finished: list[dict[str, float]] = []

    @property
    def steps(self) -> int:
        return int(self.model.num_timesteps)

    @property
    def updates(self) -> int:
        """Gradient steps so far (SB3's count: epochs x minibatches per rollout)."""
        return int(self.model._n_updates)

    def scalars(self) -> dict[str, float]:
        """Nothing beyond SB3's own ``train/*`` and ``rollout/*`` logs (``set_logger``)."""
        return {}

    def set_logger(self, folder: str) -> None:
        """Send SB3's own training metrics (``train/*``, ``rollout/*``) to TensorBoard in ``folder``."""
        from stable_baselines3.common.logger import configure

        self.model.set_logger(configure(folder, ["tensorboard"]))

    def learn(self, total_timesteps: int, hook: Callable[["CPPOTrainer"], None] | None = None) -> None:
        """Train until ``steps == total_timesteps`` (the first vectorized step that reaches it: collection stops
        there, so a last partial rollout is collected but not trained on); ``hook(self)`` after every step.

        Finished episodes go to ``finished`` as ``{"return", "length", "success", "collisions"}`` with
        MADDPG's meanings: the world's undiscounted team return, steps, 1.0 when every goal was covered with
        no collision in the episode, and the episode's new contacts.
        """
        from stable_baselines3.common.callbacks import BaseCallback

        trainer = self
        collisions = np.zeros(self.env.num_envs, dtype=np.int64)  # new contacts of each running episode

        class Hook(BaseCallback):
            def _on_training_start(self) -> None:
                collisions[:] = 0  # SB3 may have reset the environments for this call

            def _on_step(self) -> bool:
                for i, info in enumerate(self.locals.get("infos", ())):
                    collisions[i] += info["collisions"]
                    if "episode" in info:
                        trainer.finished.append({"return": float(info["episode"]["r"]),
                                                 "length": int(info["episode"]["l"]),
                                                 "success": float(info["is_success"] and collisions[i] == 0),
                                                 "collisions": int(collisions[i])})
                        collisions[i] = 0
                if hook is not None:
                    hook(trainer)
                return trainer.steps < total_timesteps

        remaining = total_timesteps - self.steps
        if remaining > 0:
            self.model.learn(remaining, callback=Hook(), reset_num_timesteps=False)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic joint action ``(B, N, A)`` for observations ``(B, N, obs_dim)``."""
        b = obs.shape[0]
        actions, _ = self.model.policy.predict(obs.reshape(b, -1), deterministic=True)
        return np.asarray(actions, dtype=np.float64).reshape(b, self.robots, self.action_dim)

    def model_state(self) -> dict[str, torch.Tensor]:
        return {f"policy.{k}": v for k, v in self.model.policy.state_dict().items()}

    def training_state(self) -> dict[str, Any]:
        return {"optimizer": self.model.policy.optimizer.state_dict(), "steps": self.steps}

    def replay_state(self) -> None:
        return None

    def warm_start(self, model: Mapping[str, torch.Tensor], parent_meta: Mapping[str, Any]) -> None:
        """Start from a parent checkpoint's policy (``--init-from``): same shapes only."""
        self.load(model, None)

    def load(self, model: Mapping[str, torch.Tensor], training: Mapping[str, Any] | None,
             replay: Any = None) -> None:
        """Restore the policy (and, for resuming, its optimizer and the step counter). The rollout
        buffer is not saved: the resumed run starts a fresh rollout on new scenarios."""
        from toolkit.checkpoint import load_state_dict_checked, prefixed

        load_state_dict_checked(self.model.policy, prefixed(model, "policy"), "resume")
        if training is not None:
            self.model.policy.optimizer.load_state_dict(training["optimizer"])
            self.model.num_timesteps = int(training["steps"])
            self.env.seed(self.config.seed * 1_000_003 + self.steps)  # used by the reset at the next learn()
