"""A population of K skip learners' networks, stacked: one batched forward acts for all members.

Member ``k`` of a population is exactly a single-seed learner's networks (actor π, skip critic
Q̄, the 1-step twin critic Q of the ``"separate"`` layout, and their targets), built from that
learner's own modules, so member ``k`` starts from the weights a single-seed trial with seed
``k`` starts from.  Every weight gets a leading member dimension and every layer is one
batched matmul (``baddbmm``) over the members, as :class:`~tte.algorithms.networks.TwinCritic`
already does for its two twins.  Nothing is shared between members: their slices never mix in
a forward or a backward pass.

Why stacked weights and ``baddbmm`` rather than ``torch.func.stack_module_state`` + ``vmap``:
both end in batched gemms on CPU, and ``benchmarks/compare_vmap.py`` (K = 10, LunarLander's
nets, forward + backward, one thread of a loaded AMD EPYC) measured the stacked form faster
(medians 230 and 281 ms, alternating with vmap's 322 and 302 ms); the stacked layers also keep
control of each gemm's orientation (:class:`_BatchedLinear`), which is what makes a population of one
reproduce the single-seed learner bit for bit (``tests/test_algorithms_population.py``; at
K > 1 a member agrees with its single-seed run to rounding).

Layouts (as in :mod:`tte.algorithms.networks`): an ``nn.Linear`` MLP (the actor, the single
skip critic) keeps ``weight [K, out, in]`` and ``bias [K, out]``; a twin critic keeps
``weights [K, 2, in, out]`` and ``biases [K, 2, 1, out]``.  Shapes: ``obs [K, B, obs_dim]``,
``act [K, B, act_dim]``; a linear net returns ``[K, B, out]``, a twin ``[K, 2, B, out]``.

Pure torch (no Ray): the RLlib glue is :mod:`tte.algorithms.rllib.pack`; the update of all
members at once is :mod:`tte.algorithms.population_update`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from tte.algorithms.networks import Actor, TwinCritic

#: The networks of a learner, in the order of its module's state dict.
NETS = ("pi", "skip_q", "q")


class _BatchedLinear(torch.autograd.Function):
    """``x [K, B, in] @ W[k]ᵀ + b[k]`` per member, with ``nn.Linear``'s own backward per member.

    A plain ``baddbmm(b, x, Wᵀ)`` gives the same forward, but autograd would form the weight
    gradient as ``xᵀ g`` (``[in, out]``) where ``F.linear`` forms ``gᵀ x`` (``[out, in]``,
    the weight's layout): another summation order, and Adam's first steps (``±lr`` wherever
    a gradient is near 0) turn last-bit differences into ``lr``-sized ones.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, w)
        return torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))

    @staticmethod
    def backward(ctx: Any, g: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w = ctx.saved_tensors
        gx = torch.bmm(g, w) if ctx.needs_input_grad[0] else None
        gw = torch.bmm(g.transpose(1, 2), x) if ctx.needs_input_grad[1] else None
        gb = g.sum(1) if ctx.needs_input_grad[2] else None
        return gx, gw, gb


class StackedNet:
    """K copies of one MLP (``nn.Linear`` layers or a twin critic), member dimension first.

    ``weights`` / ``biases``: one stacked leaf tensor per layer (``requires_grad`` for a main
    net, not for a target).  ``tanh``: the actor's output squashing.
    """

    def __init__(self, weights: list[torch.Tensor], biases: list[torch.Tensor], *, twin: bool,
                 tanh: bool) -> None:
        self.weights, self.biases, self.twin, self.tanh = weights, biases, twin, tanh

    @classmethod
    def from_modules(cls, modules: Sequence[nn.Module], requires_grad: bool = True) -> StackedNet:
        """Stacks K single-seed networks (all :class:`TwinCritic`, or all ``.net`` MLPs)."""
        twin = isinstance(modules[0], TwinCritic)
        if twin:
            n_layers = len(modules[0].weights)
            ws = [torch.stack([m.weights[i].detach() for m in modules]) for i in range(n_layers)]
            bs = [torch.stack([m.biases[i].detach() for m in modules]) for i in range(n_layers)]
        else:
            linears = [[layer for layer in m.net if isinstance(layer, nn.Linear)] for m in modules]
            ws = [torch.stack([ls[i].weight.detach() for ls in linears]) for i in range(len(linears[0]))]
            bs = [torch.stack([ls[i].bias.detach() for ls in linears]) for i in range(len(linears[0]))]
        tensors = [t.clone().requires_grad_(requires_grad) for t in ws + bs]
        half = len(tensors) // 2
        return cls(tensors[:half], tensors[half:], twin=twin,
                   tanh=any(isinstance(x, nn.Tanh) for x in getattr(modules[0], "net", ())))

    def to(self, device: torch.device | str) -> StackedNet:
        """The same net with its tensors on ``device`` (leaves again, same ``requires_grad``)."""
        move = [p.detach().to(device).requires_grad_(p.requires_grad) for p in self.parameters()]
        half = len(move) // 2
        return StackedNet(move[:half], move[half:], twin=self.twin, tanh=self.tanh)

    @property
    def size(self) -> int:
        """K, the number of members."""
        return int(self.weights[0].shape[0])

    @property
    def out_dim(self) -> int:
        """Outputs per member (per twin)."""
        return int(self.biases[-1].shape[-1])

    def parameters(self) -> list[torch.Tensor]:
        """The stacked tensors, weights then biases."""
        return [*self.weights, *self.biases]

    def member_views(self, k: int) -> list[torch.Tensor]:
        """Member ``k``'s slices of :meth:`parameters`, sharing their storage (each a
        contiguous tensor of the single-seed parameter's shape, for the optimizer)."""
        return [nn.Parameter(p.data[k], requires_grad=True) for p in self.parameters()]

    def slice(self, start: int, stop: int, requires_grad: bool = False) -> StackedNet:
        """Members ``start .. stop - 1``, sharing storage (detached slices)."""
        cut = [p.detach()[start:stop].requires_grad_(requires_grad) for p in self.parameters()]
        half = len(cut) // 2
        return StackedNet(cut[:half], cut[half:], twin=self.twin, tanh=self.tanh)

    def target(self) -> StackedNet:
        """A detached copy (the Polyak target)."""
        return StackedNet([w.detach().clone() for w in self.weights],
                          [b.detach().clone() for b in self.biases], twin=self.twin, tanh=self.tanh)

    def __call__(self, x: torch.Tensor, *, squash: bool = True) -> torch.Tensor:
        """``x [K, B, in]`` -> ``[K, B, out]`` (``[K, 2, B, out]`` for a twin); ``squash``
        False: an actor's output before its tanh."""
        last = len(self.weights) - 1
        if self.twin:
            K, B, d = x.shape
            n = self.weights[0].shape[1]
            x = x.unsqueeze(1).expand(K, n, B, d).reshape(K * n, B, d)
            for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
                x = torch.baddbmm(b.flatten(0, 1), x, w.flatten(0, 1))
                x = torch.relu(x) if i < last else x
            return x.view(K, n, B, -1)
        one = x.shape[0] == 1  # one member: nn.Linear's own 2-d kernels (no batched copies)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = F.linear(x[0], w[0], b[0]).unsqueeze(0) if one else _BatchedLinear.apply(x, w, b)
            x = torch.relu(x) if i < last else x
        return torch.tanh(x) if self.tanh and squash else x

    def first(self, x: torch.Tensor) -> torch.Tensor:
        """``x [K, B, in]`` -> ``[K, B, out]``: each member's first twin alone (the actor's
        objective, :meth:`TwinCritic.first`)."""
        last = len(self.weights) - 1
        one = x.shape[0] == 1  # one member: TwinCritic.first's own addmm
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.addmm(b[0, 0], x[0], w[0, 0]).unsqueeze(0) if one else torch.baddbmm(b[:, 0], x, w[:, 0])
            x = torch.relu(x) if i < last else x
        return x

    def member_state(self, k: int, prefix: str) -> dict[str, torch.Tensor]:
        """Member ``k`` in its single-seed module's state-dict layout, keys under ``prefix``
        (``skip_q.weights.0`` for a twin, ``pi.net.0.weight`` for an MLP), on the CPU."""
        out: dict[str, torch.Tensor] = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if self.twin:
                out[f"{prefix}.weights.{i}"] = w[k].detach().cpu().clone()
                out[f"{prefix}.biases.{i}"] = b[k].detach().cpu().clone()
            else:  # nn.Sequential: Linear, ReLU, Linear, ReLU, Linear (, Tanh)
                out[f"{prefix}.net.{2 * i}.weight"] = w[k].detach().cpu().clone()
                out[f"{prefix}.net.{2 * i}.bias"] = b[k].detach().cpu().clone()
        return out


def critic_input(obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """``[K, B, obs_dim + act_dim]``: what every critic reads."""
    return torch.cat([obs, act], dim=-1)


class Population:
    """K members' networks and targets, their RNG streams, and acting for all of them.

    Args:
        modules: K single-seed learner modules (objects with ``pi``, ``skip_q``, ``q`` and,
            if made, ``target_pi`` / ``target_skip_q`` / ``target_q``), member ``k`` built
            exactly as a single-seed trial with ``seeds[k]`` builds its module.
        seeds: the members' seeds (K of them).
        generators: member ``k``'s torch RNG (exploration noise, ε-greedy, target smoothing
            noise); default ``torch.Generator().manual_seed(seeds[k])``.
        exploration_noise, skip_epsilon: σ of the Gaussian action noise and ε of the
            ε-greedy skip choice (Table 2).
        device: where the stacked weights live and the forwards run (``"cpu"``, ``"cuda"``).
            On another device than the CPU each member's generator is a generator of that
            device, seeded from a draw of its CPU stream (a CUDA stream differs from the
            CPU's, so a CUDA run is not the CPU run's numbers); on the CPU the generators are
            used as given and every number is what it is without ``device``.

    Acting runs where the weights are: :meth:`act` takes CPU observations, moves them to the
    device and returns the actions on the CPU.  One batched forward per skip decision costs
    two small copies, against keeping (and syncing after every round of updates) a CPU copy
    of every actor and skip critic; and each member keeps one stream of random draws for
    acting and updating, as a single-seed learner does.
    """

    def __init__(self, modules: Sequence[Any], seeds: Sequence[int], *,
                 generators: Sequence[torch.Generator] | None = None,
                 exploration_noise: float = 0.1, skip_epsilon: float = 0.1,
                 device: torch.device | str = "cpu") -> None:
        if len(modules) != len(seeds) or not modules:
            raise ValueError(f"{len(modules)} modules for {len(seeds)} seeds")
        self.seeds = [int(s) for s in seeds]
        self.nets: dict[str, StackedNet] = {}
        self.targets: dict[str, StackedNet] = {}
        for name in NETS:
            members = [getattr(m, name, None) for m in modules]
            if members[0] is None:
                continue
            self.nets[name] = StackedNet.from_modules(members)
            made = [getattr(m, f"target_{name}", None) for m in modules]
            self.targets[name] = (StackedNet.from_modules(made, requires_grad=False)
                                  if made[0] is not None else self.nets[name].target())
        self.twin_skip = "skip_q" in self.nets and self.nets["skip_q"].twin
        self.act_dim = self.nets["pi"].out_dim
        self.max_skip = self.nets["skip_q"].out_dim if "skip_q" in self.nets else 1
        self.device = torch.device(device)
        gens = list(generators) if generators is not None else [
            torch.Generator().manual_seed(s) for s in self.seeds]
        if self.device.type != "cpu":
            self.nets = {n: net.to(self.device) for n, net in self.nets.items()}
            self.targets = {n: net.to(self.device) for n, net in self.targets.items()}
            gens = [torch.Generator(self.device).manual_seed(
                int(torch.randint(0, 2**62, (1,), generator=g))) for g in gens]
        self.generators = gens
        self.exploration_noise, self.skip_epsilon = float(exploration_noise), float(skip_epsilon)
        #: members still trained and stepped (a failed member is masked out)
        self.active = torch.ones(len(self.seeds), dtype=torch.bool)

    @property
    def size(self) -> int:
        """K, the number of members."""
        return len(self.seeds)

    def group(self, start: int, stop: int) -> Population:
        """Members ``start .. stop - 1`` as a population sharing this one's storage and
        generators (their stacked slices are leaves of their own, for a separate backward)."""
        view = object.__new__(Population)
        view.__dict__.update(self.__dict__)
        view.seeds, view.generators = self.seeds[start:stop], self.generators[start:stop]
        view.nets = {n: net.slice(start, stop, requires_grad=True) for n, net in self.nets.items()}
        view.targets = {n: net.slice(start, stop) for n, net in self.targets.items()}
        view.active = self.active[start:stop]
        return view

    # -- acting --------------------------------------------------------------------
    def skip_values(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[K, N, J]``: the Q̄ that picks j (the twins' minimum for a twin skip critic)."""
        q = self.nets["skip_q"](critic_input(obs, act))
        return q.min(dim=1).values if self.twin_skip else q

    def act(self, obs: torch.Tensor, explore: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs [K, N, obs_dim]`` -> ``(a [K, N, act_dim] in [-1, 1], j - 1 [K, N])``, on the CPU.

        Deterministic: ``a = π(s)``, ``j = argmax_j Q̄(s, a, j)``.  Exploring (the single-seed
        module's ``_forward_exploration``, member ``k``'s draws from its own generator in the
        same order): ``a = clip(π(s) + σ ε)``, then with probability ε a uniform j.
        """
        K, N, dev = obs.shape[0], obs.shape[1], self.device
        obs = obs.to(dev)
        with torch.no_grad():
            a = self.nets["pi"](obs)
            if explore:
                noise = torch.stack([torch.randn((N, self.act_dim), generator=g, device=dev)
                                     for g in self.generators])
                a = (a + self.exploration_noise * noise).clamp(-1.0, 1.0)
            if self.max_skip == 1:
                return a.cpu(), torch.zeros((K, N), dtype=torch.long)
            j = self.skip_values(obs, a).argmax(dim=-1)
            if explore:
                draws = []
                for g in self.generators:
                    coin = torch.rand((N,), generator=g, device=dev) < self.skip_epsilon
                    draws.append((coin, torch.randint(0, self.max_skip, (N,), generator=g, device=dev)))
                coins = torch.stack([c for c, _ in draws])
                j = torch.where(coins, torch.stack([r for _, r in draws]), j)
            return a.cpu(), j.cpu()

    def member_target_q(self, k: int) -> Any:
        """Member ``k``'s target twin critic as a callable ``(obs [P, d], act [P, k]) -> [2, P]``
        on the CPU (what IBRL's choice between proposals reads, ``ibrl.proposal_values``); it
        shares the target's storage, so it follows every Polyak step."""
        net = self.targets["q"].slice(k, k + 1)

        def target_q(obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
            x = critic_input(obs.to(self.device)[None], act.to(self.device)[None])
            return net(x)[0].squeeze(-1).cpu()
        return target_q

    # -- members as single-seed modules ----------------------------------------------
    def member_state_dict(self, k: int) -> dict[str, torch.Tensor]:
        """Member ``k`` in the single-seed ``TTETorchRLModule`` state-dict layout (networks
        then targets, the keys :func:`tte.algorithms.checkpoint.load_policy` reads)."""
        out: dict[str, torch.Tensor] = {}
        for name, net in self.nets.items():
            out |= net.member_state(k, name)
        for name, net in self.targets.items():
            out |= net.member_state(k, f"target_{name}")
        return out

    def member_actor(self, k: int) -> Actor:
        """Member ``k``'s actor π as a single-seed :class:`~tte.algorithms.networks.Actor`."""
        pi = self.nets["pi"]
        obs_dim = int(pi.weights[0].shape[2])
        hidden = tuple(int(w.shape[1]) for w in pi.weights[:-1])
        actor = Actor(obs_dim, self.act_dim, hidden)
        actor.load_state_dict({k_[3:]: v for k_, v in pi.member_state(k, "pi").items()})
        return actor

    # -- checkpoint ----------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Every member's weights and targets (on the CPU), generator and the active mask."""
        return {"nets": {n: [p.detach().cpu().clone() for p in net.parameters()] for n, net in self.nets.items()},
                "targets": {n: [p.cpu().clone() for p in net.parameters()] for n, net in self.targets.items()},
                "generators": [g.get_state() for g in self.generators],
                "active": self.active.clone()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restores :meth:`get_state` in place (optimizer views stay valid)."""
        with torch.no_grad():
            for group, nets in (("nets", self.nets), ("targets", self.targets)):
                for name, net in nets.items():
                    for p, saved in zip(net.parameters(), state[group][name], strict=True):
                        p.copy_(saved)
        for g, s in zip(self.generators, state["generators"], strict=True):
            g.set_state(s)
        self.active = state["active"].clone()
