"""Reading a trained agent from an RLlib checkpoint without RLlib.

An Algorithm checkpoint (``algo.save_to_path``, Tune's ``checkpoint_*``) is a tree of
components; the trained module lives in :data:`MODULE_PATH`.  That directory holds (checked
against Ray 2.61):

- ``metadata.json``: ``{"state_file": "module_state", "ray_version": ..., ...}``;
- ``module_state.pkl``: a pickle of the module's ``state_dict`` as an ``OrderedDict`` of
  numpy arrays (``pi.net.<i>.weight`` ..., ``skip_q.net.<i>.weight`` ..., the critics and
  the targets);
- ``class_and_ctor_args.pkl``: how RLlib rebuilds the module (needs RLlib; not read here).

:func:`load_policy` reads the actor ``pi`` and the skip critic ``skip_q`` into
:class:`~tte.algorithms.networks.Actor` / :class:`~tte.algorithms.networks.SkipCritic`
(``skip_q.net.*``) or :class:`~tte.algorithms.networks.TwinSkipCritic`
(``skip_q.weights.*``, ``actor_critic="skip"``), sizes read from the weights, and returns a :class:`~tte.algorithms.policy.SkipPolicy`.
The state pickle is read with an unpickler that only rebuilds dicts and numpy arrays.
Pure: torch, numpy and the standard library.
"""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path

import numpy as np
import torch

from tte.algorithms.networks import Actor, SkipCritic, TwinSkipCritic
from tte.algorithms.policy import SkipPolicy

#: Where an Algorithm checkpoint keeps the learner's module (checked against Ray 2.61).
MODULE_PATH = Path("learner_group") / "learner" / "rl_module" / "default_policy"
#: Where a pack's checkpoint keeps member ``k``'s module state (same files as MODULE_PATH).
PACK_PATH = Path("pack")

#: The globals a module-state pickle may name: the dict and what numpy arrays are made of.
_ALLOWED = {
    ("collections", "OrderedDict"),
    ("numpy", "dtype"),
    ("numpy", "ndarray"),
    ("numpy._core.numeric", "_frombuffer"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.multiarray", "scalar"),
}


class CheckpointError(ValueError):
    """Not a checkpoint this module can read; ``str(err)`` says why in one line."""


class _StateUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) not in _ALLOWED:
            raise CheckpointError(f"module state names {module}.{name}: not a plain state dict")
        return super().find_class(module, name)


def is_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` is an Algorithm checkpoint with a learner module."""
    return (Path(path) / MODULE_PATH).is_dir()


def member_dir(checkpoint: str | Path, member: int) -> Path:
    """Member ``member``'s module directory in a pack's checkpoint."""
    return Path(checkpoint) / PACK_PATH / f"member_{int(member)}"


def pack_size(checkpoint: str | Path) -> int:
    """How many members a pack's checkpoint holds (0: a single-seed checkpoint)."""
    pack = Path(checkpoint) / PACK_PATH
    return len(list(pack.glob("member_*"))) if pack.is_dir() else 0


def write_member_states(checkpoint: str | Path, states: list[dict]) -> None:
    """Writes each member's module state dict (name -> tensor) in the layout of
    :data:`MODULE_PATH` (``metadata.json`` + ``module_state.pkl`` of numpy arrays)."""
    from collections import OrderedDict

    for k, state in enumerate(states):
        d = member_dir(checkpoint, k)
        d.mkdir(parents=True, exist_ok=True)
        (d / "metadata.json").write_text(json.dumps({"state_file": "module_state", "member": k}))
        arrays = OrderedDict((name, t.detach().cpu().numpy()) for name, t in state.items())
        with (d / "module_state.pkl").open("wb") as f:
            pickle.dump(arrays, f)


def read_module_state(checkpoint: str | Path, member: int | None = None) -> dict[str, np.ndarray]:
    """The learner module's state dict (name -> array) of an Algorithm checkpoint (of pack
    member ``member``)."""
    if member is None and pack_size(checkpoint):
        raise CheckpointError(f"{checkpoint}: a pack of {pack_size(checkpoint)} members: pass "
                              "member=0..K-1")
    module_dir = Path(checkpoint) / MODULE_PATH if member is None else member_dir(checkpoint, member)
    if member is not None and not module_dir.is_dir():
        raise CheckpointError(f"{checkpoint}: no pack member {member} ({pack_size(checkpoint)} members)")
    try:  # checked against Ray 2.61: metadata.json names the state file without its suffix
        meta = json.loads((module_dir / "metadata.json").read_text())
        state_file = module_dir / f"{meta['state_file']}.pkl"
        with state_file.open("rb") as f:
            state = _StateUnpickler(f).load()
    except CheckpointError:
        raise
    except (OSError, ValueError, KeyError, pickle.UnpicklingError, EOFError) as exc:
        raise CheckpointError(f"{module_dir}: no readable module state ({exc})") from None
    if not isinstance(state, dict) or not all(isinstance(v, np.ndarray) for v in state.values()):
        raise CheckpointError(f"{module_dir}: the module state is not a dict of arrays")
    return dict(state)


def _layers(state: dict[str, np.ndarray], net: str) -> list[np.ndarray]:
    """The weight matrices ``[out, in]`` of ``<net>.net.<i>.weight``, in layer order."""
    pattern = re.compile(rf"^{net}\.net\.(\d+)\.weight$")
    found = sorted((int(m.group(1)), v) for k, v in state.items() if (m := pattern.match(k)))
    return [v for _, v in found]


def _twin_layers(state: dict[str, np.ndarray], net: str) -> list[np.ndarray]:
    """The stacked weights ``[2, in, out]`` of ``<net>.weights.<i>`` (a twin), in layer order."""
    pattern = re.compile(rf"^{net}\.weights\.(\d+)$")
    found = sorted((int(m.group(1)), v) for k, v in state.items() if (m := pattern.match(k)))
    return [v for _, v in found]


def _sub_state(state: dict[str, np.ndarray], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix):]: torch.from_numpy(np.array(v)) for k, v in state.items()
            if k.startswith(prefix)}


def load_policy(checkpoint: str | Path, member: int | None = None) -> SkipPolicy:
    """The trained actor and skip critic of an Algorithm checkpoint as a :class:`SkipPolicy`
    (of a pack's member ``member``, whose state has the single-seed layout).

    Raises :class:`CheckpointError` if ``checkpoint`` has no readable module state or its
    weights do not fit the networks of :mod:`tte.algorithms.networks`.
    """
    state = read_module_state(checkpoint, member)
    pi_layers = _layers(state, "pi")
    if not pi_layers:
        raise CheckpointError(f"{checkpoint}: the module state has no actor (pi.net.*)")
    obs_dim, act_dim = int(pi_layers[0].shape[1]), int(pi_layers[-1].shape[0])
    hidden = tuple(int(w.shape[0]) for w in pi_layers[:-1])
    try:
        pi = Actor(obs_dim, act_dim, hidden)
        pi.load_state_dict(_sub_state(state, "pi."))
        skip_q: SkipCritic | TwinSkipCritic | None = None
        if q_layers := _layers(state, "skip_q"):
            q_hidden = tuple(int(w.shape[0]) for w in q_layers[:-1])
            skip_q = SkipCritic(obs_dim, act_dim, int(q_layers[-1].shape[0]), q_hidden)
        elif twin := _twin_layers(state, "skip_q"):
            q_hidden = tuple(int(w.shape[2]) for w in twin[:-1])
            skip_q = TwinSkipCritic(obs_dim, act_dim, int(twin[-1].shape[2]), q_hidden)
        elif any(k.startswith("skip_q.") for k in state):
            raise CheckpointError(f"{checkpoint}: a skip critic of another layout than "
                                  "SkipCritic (skip_q.net.*) or TwinSkipCritic (skip_q.weights.*)")
        if skip_q is not None:
            skip_q.load_state_dict(_sub_state(state, "skip_q."))
    except RuntimeError as exc:  # load_state_dict: missing, unexpected or misshapen weights
        raise CheckpointError(f"{checkpoint}: weights do not fit the networks ({exc})") from None
    return SkipPolicy(pi, skip_q)
