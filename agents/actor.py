"""A trained policy's deterministic actor as plain NumPy, stored as weights only.

Evaluation needs only the actor's deterministic action: the mean of PPO's Gaussian, ``tanh`` of
SAC's mean, TD3's ``mu``. :class:`MlpActor` holds those layers as float64 arrays and runs them
on one observation or a batch with the same arithmetic, so one arm and N arms get the same
actions to rounding (torch's float32 kernels differ between batch sizes by an ulp, which a
closed loop amplifies to 1e-6). It is read from a live SB3 model (:meth:`MlpActor.from_sb3`)
or from a ``safetensors`` file, which holds tensors and a small JSON header only: loading one
runs no code (an SB3 ``.zip`` is unpickled).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "identity": lambda x: x,
}
_TORCH_NAMES = {"Tanh": "tanh", "ReLU": "relu", "Identity": "identity"}

#: Why an SB3 zip is not loaded without asking: the message of every refusal (the actor files of
#: this module hold weights only).
PICKLE_WARNING = (
    "is an SB3 model zip, which holds Python pickles: loading one can run any code it contains. "
    "Load it only if you made it or trust its source, with --trust-pickle (crobot-eval) or "
    "trust_pickle=True; crobot-train also writes best_actor.safetensors, weights only, which loads without it."
)


@dataclass
class MlpActor:
    """``a = clip(squash(W_k act(... act(W_1 x + b_1)) + b_k), -1, 1)``.

    Attributes:
        weights, biases: the layers, ``(out, in)`` and ``(out,)`` float64 each.
        activation: between hidden layers (``tanh``, ``relu``, ``identity``).
        squash: ``tanh`` on the output (SAC, TD3) or not (PPO).
        steps: the environment steps the policy was trained for, when known (it names the
            policy's row in tables: see :func:`agents.policies.load_policy_factory`).
    """

    weights: list
    biases: list
    activation: str = "tanh"
    squash: bool = False
    steps: int | None = None

    def __post_init__(self) -> None:
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"Unknown activation {self.activation!r}; known: {', '.join(_ACTIVATIONS)}.")
        if not self.weights or len(self.weights) != len(self.biases):
            raise ValueError("MlpActor needs as many weight matrices as bias vectors (at least one layer).")
        self.weights = [np.asarray(w, dtype=np.float64) for w in self.weights]
        self.biases = [np.asarray(b, dtype=np.float64) for b in self.biases]
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[0],) or (i and w.shape[1] != self.weights[i - 1].shape[0]):
                raise ValueError(f"MlpActor layer {i}: weight {w.shape} and bias {b.shape} do not chain.")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ValueError(f"MlpActor layer {i} has non-finite weights.")

    @property
    def n_inputs(self) -> int:
        return self.weights[0].shape[1]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions for ``(n_inputs,)`` or ``(N, n_inputs)`` observations."""
        return np.clip(self.raw(obs), -1.0, 1.0)

    def raw(self, obs: np.ndarray) -> np.ndarray:
        """The network's output before the clip to ``[-1, 1]`` (``tanh``-squashed where
        ``squash``): a plain PPO model's mean, which SB3 clips to its own action box."""
        x = np.asarray(obs, dtype=np.float64)
        act = _ACTIVATIONS[self.activation]
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            if i < last:
                x = act(x)
        return np.tanh(x) if self.squash else x

    def predict(self, obs, deterministic: bool = True):
        """SB3's ``predict`` signature: ``(action, None)``."""
        return self(obs), None

    # ------------------------------------------------------------------ SB3
    @classmethod
    def from_sb3(cls, model) -> MlpActor:
        """The deterministic actor of an SB3 PPO, A2C, SAC or TD3 model with an MLP policy."""
        import torch.nn as nn

        policy = model.policy
        if hasattr(policy, "mlp_extractor"):  # PPO / A2C: policy_net then action_net, no squash
            modules = [*policy.mlp_extractor.policy_net, policy.action_net]
            squash = bool(getattr(policy, "squash_output", False))
        elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC: tanh(mu(latent))
            modules, squash = [*policy.actor.latent_pi, policy.actor.mu], True
        elif hasattr(policy, "actor") and isinstance(getattr(policy.actor, "mu", None), nn.Sequential):  # TD3
            modules, squash = list(policy.actor.mu), False
        else:
            raise ValueError(f"Cannot read the actor of a {type(policy).__name__}: an MLP policy of PPO, A2C, SAC or TD3 is needed.")
        extractor = getattr(policy, "features_extractor", None)
        if extractor is not None and type(extractor).__name__ != "FlattenExtractor":
            raise ValueError(f"Cannot read a {type(extractor).__name__} features extractor; only flat observations are supported.")
        weights, biases, acts = [], [], set()
        for m in modules:
            if isinstance(m, nn.Linear):
                weights.append(m.weight.detach().cpu().double().numpy().copy())
                biases.append(m.bias.detach().cpu().double().numpy().copy())
            elif type(m).__name__ == "Tanh" and m is modules[-1]:
                squash = True  # TD3's output layer
            elif type(m).__name__ in _TORCH_NAMES:
                acts.add(_TORCH_NAMES[type(m).__name__])
            else:
                raise ValueError(f"Cannot read a {type(m).__name__} layer of the actor.")
        if len(acts) > 1:
            raise ValueError(f"The actor mixes activations {sorted(acts)}; one is supported.")
        steps = getattr(model, "num_timesteps", None)
        return cls(weights, biases, acts.pop() if acts else "identity", squash, int(steps) if steps is not None else None)

    # ----------------------------------------------------------- safetensors
    def save(self, path: str | Path) -> None:
        """Write the actor to ``path`` (safetensors: tensors and a JSON header, no code)."""
        from safetensors.numpy import save_file

        tensors = {f"layer{i}.weight": w for i, w in enumerate(self.weights)}
        tensors.update({f"layer{i}.bias": b for i, b in enumerate(self.biases)})
        meta = {"format": "crobot-gym MlpActor", "activation": self.activation, "squash": json.dumps(self.squash),
                "layers": str(len(self.weights))}  # fmt: skip
        if self.steps is not None:
            meta["steps"] = str(int(self.steps))
        save_file(tensors, str(path), metadata=meta)

    @classmethod
    def load(cls, path: str | Path) -> MlpActor:
        """Read an actor written by :meth:`save`; a file that is not one raises ``ValueError``."""
        try:
            from safetensors import SafetensorError, safe_open
        except ImportError as exc:
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(f'Reading the actor {path} needs safetensors: pip install -e ".[policies]" in the crobot-gym folder (or the rl extra).') from exc

        try:
            with safe_open(str(path), framework="numpy") as f:
                meta = f.metadata() or {}
                if meta.get("format") != "crobot-gym MlpActor":
                    raise ValueError(f"{path} is not a crobot-gym actor file (its header has no 'format: crobot-gym MlpActor').")
                n = int(meta["layers"])
                weights = [f.get_tensor(f"layer{i}.weight") for i in range(n)]
                biases = [f.get_tensor(f"layer{i}.bias") for i in range(n)]
                steps = int(meta["steps"]) if "steps" in meta else None
                return cls(weights, biases, meta["activation"], json.loads(meta["squash"]), steps)
        except (SafetensorError, OSError, KeyError, ValueError, json.JSONDecodeError) as exc:
            if isinstance(exc, ValueError) and str(exc).startswith(str(path)):
                raise
            raise ValueError(f"{path} is not a readable actor file ({type(exc).__name__}: {exc}).") from exc
