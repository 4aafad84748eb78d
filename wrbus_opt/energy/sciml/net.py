"""Members of the physics-anchored Sci-ML residual ensemble (paper section "Physics-anchored
Sci-ML residual ensemble", eqs. ``residual``, ``loss``, ``ens_mean``, ``ens_var``).

Each member ``m`` corrects the lumped physics backbone ``f`` (hourly cabin thermal demand
[kWh], ``f >= 0``) by a bounded multiplicative residual and carries a variance head::

    mu_m  = f + lambda * f * tanh(h_m(z)) = f * g_m(z),  g_m = 1 + lambda tanh(h_m)
    s2_m  = f**2 * (softplus(v_m(z)) + floor_rel) + floor_abs   (variance proxy)

so ``|mu_m - f| <= lambda * f`` for any weights. Training minimises the Gaussian negative
log-likelihood (mean and variance members, Lakshminarayanan et al. 2017) plus
``lambda_wd * ||phi||^2`` (eq. ``loss``). The five members (fixed seeds) combine by eqs.
``ens_mean``/``ens_var``.

This module holds one member: its hyperparameters (:class:`SciMLConfig`), the network
(:class:`ResidualNet`), its initialisation and its outputs (:func:`member_outputs`, eq.
``residual``). Training is in :mod:`wrbus_opt.energy.sciml.train`, the ensemble (prediction,
save, load) in :mod:`wrbus_opt.energy.sciml.ensemble`, fitting and model selection in
:mod:`wrbus_opt.energy.sciml.fit`.

Monotonicity in the heating degree ``delta = (T_set - T)_+`` (by construction)
------------------------------------------------------------------------------
The paper enforces "a larger heating degree must not reduce heating energy" with the one-sided
penalty of eq. ``loss``, evaluated at the training inputs. With the training support
``T >= -2 degC`` that penalty never sees the cold tail, and an unconstrained member can (and on
the Durham EnergyPlus reference did) bend down below about -15 degC. With
``SciMLConfig.monotone_delta`` (the default) each member is instead monotone *by construction*:
``h_m`` is a non-decreasing function of the normalised ``delta`` column for every value of its
weights, because every path from that input to ``h`` has non-negative weights (the ``delta``
column of the first layer, all deeper trunk layers and the ``h`` row of the head are used
through ``|w|``) and ``tanh`` is increasing. The other covariates enter the first layer freely
and the variance head ``v`` is unconstrained. Hence ``g_m = 1 + lambda tanh(h_m)`` is
non-decreasing and ``>= 1 - lambda >= 0``, and for every backbone ``f >= 0`` that is
non-decreasing in ``delta`` the product ``mu_m = f g_m`` is non-decreasing in ``delta`` over the
whole real line (no range limit, no training-support condition).

Why this option and not a weaker one. (i) Penalising falls at unlabelled colder collocation
points (eq. ``loss`` evaluated off the data) only makes violations rare, and only on the
sampled range. (ii) The exact condition ``d/d delta [f g] >= 0`` only bounds how fast ``g`` may
fall relative to ``f'/f``, but ``f`` is not fixed: :meth:`SciMLEnsemble.cabin_factor` returns
``g`` alone and the simulator multiplies it onto the physics demand of every leg (other door
cycles, occupancy, ...). ``g`` non-decreasing is the condition that keeps ``f g`` monotone for
*every* non-decreasing ``f >= 0`` (necessary, too: where some admissible ``f`` is locally flat,
a falling ``g`` makes ``f g`` fall). It is also what the reference shows at every hour of the
day: on the training support ``y / f`` rises with ``delta`` (service hours ~0.1 warm to ~0.6 at
-2 degC). With one hidden layer the restriction loses nothing beyond monotonicity itself (``tanh``
is odd, so any unit with ``w_out w_delta >= 0`` can be written with both weights ``>= 0``).
The architecture costs nothing at run time. With it the eq. ``loss`` penalty is identically
zero (``f`` and ``g`` both rise with ``delta``), so it is not evaluated; ``lambda_mono`` only
acts with ``monotone_delta=False``, the paper's original, penalty-only member (kept so that
ensembles saved before this change load and predict exactly as they were trained).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from wrbus_opt.errors import InputError


@dataclass(frozen=True)
class SciMLConfig:
    """Hyperparameters of one ensemble.

    Attributes
    ----------
    residual_cap : float
        ``lambda`` of eq. ``residual``: the residual is at most this fraction of ``f``.
    hidden, n_layers : int
        Width and depth of the tanh MLP trunk of ``h_phi``.
    lambda_mono : float [(K/kWh)^2]
        Weight of the one-sided monotonicity penalty (eq. ``loss``); only used when
        ``monotone_delta`` is False (the penalty vanishes identically otherwise).
    lambda_wd : float
        Weight of ``||phi||_2^2`` (all weights and biases).
    lr : float
        Adam learning rate (full batch).
    max_epochs, patience : int
        Epoch cap and early-stopping patience on the validation NLL.
    mono_eps_k : float [K]
        Perturbation ``epsilon`` of the heating degree in the monotonicity penalty.
    var_floor_rel : float
        Floor of ``s2 / f**2`` (relative variance).
    var_floor_kwh2 : float [kWh^2]
        Absolute variance floor (keeps the NLL finite where ``f = 0``).
    n_members : int
        Ensemble size M.
    seed : int
        Member ``m`` is initialised with seed ``seed + m``.
    monotone_delta : bool
        Members monotone non-decreasing in the heating degree by construction (see the
        module docstring). False: the paper's unconstrained member with the penalty only.
    """

    residual_cap: float = 0.3
    hidden: int = 16
    n_layers: int = 2
    lambda_mono: float = 1.0
    lambda_wd: float = 1e-5
    lr: float = 2e-2
    max_epochs: int = 600
    patience: int = 50
    mono_eps_k: float = 0.5
    var_floor_rel: float = 1e-4
    var_floor_kwh2: float = 1e-4
    n_members: int = 5
    seed: int = 0
    monotone_delta: bool = True

    def __post_init__(self) -> None:
        checks = {
            "residual_cap": 0.0 <= self.residual_cap <= 1.0,
            "hidden": self.hidden >= 1,
            "n_layers": self.n_layers >= 1,
            "lambda_mono": self.lambda_mono >= 0.0,
            "lambda_wd": self.lambda_wd >= 0.0,
            "lr": self.lr > 0.0,
            "max_epochs": self.max_epochs >= 1,
            "patience": self.patience >= 1,
            "mono_eps_k": self.mono_eps_k > 0.0,
            "var_floor_rel": self.var_floor_rel > 0.0,
            "var_floor_kwh2": self.var_floor_kwh2 > 0.0,
            "n_members": self.n_members >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise InputError("SciMLConfig", name, f"invalid value {getattr(self, name)!r}")


class ResidualNet(nn.Module):
    """``z -> (h, v)``: tanh MLP trunk with a residual and a variance output.

    Parameters
    ----------
    n_inputs, hidden, n_layers : int
        Input width, trunk width and number of tanh layers.
    monotone_index : int or None
        Column of ``z`` in which ``h`` is non-decreasing for any weights: that column of the
        first layer, every deeper trunk layer and the ``h`` row of the head enter through
        ``|w|``. None: unconstrained (weights used as stored).
    generator : torch.Generator, optional
        Source of the initial weights (PyTorch's default ``nn.Linear`` initialisation, layer
        by layer in order); None: a generator seeded with 0. The global torch RNG is never
        drawn from.

    Notes
    -----
    The stored parameters (state dict) have the same names and shapes either way; the
    constraint is a reparametrisation applied in :meth:`forward`, so it holds for any values
    the optimiser or a loaded file gives them.
    """

    def __init__(
        self,
        n_inputs: int,
        hidden: int,
        n_layers: int,
        monotone_index: int | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if monotone_index is not None and not 0 <= monotone_index < n_inputs:
            raise InputError("ResidualNet", "monotone_index", f"{monotone_index} not in inputs")
        layers: list[nn.Module] = []
        width = n_inputs
        for _ in range(n_layers):
            layers += [torch.nn.utils.skip_init(nn.Linear, width, hidden), nn.Tanh()]
            width = hidden
        self.trunk = nn.Sequential(*layers)
        self.head = torch.nn.utils.skip_init(nn.Linear, width, 2)
        self.monotone_index = monotone_index
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        for lin in [*self._linears(), self.head]:
            _init_linear(lin, gen)
        with torch.no_grad():
            self.head.weight[1].mul_(0.1)
            # softplus(v) ~ 0.01 at start: relative sd ~10 %
            self.head.bias[1].fill_(math.log(math.expm1(0.01)))
        if monotone_index is not None:
            mask = torch.zeros(hidden, n_inputs, dtype=torch.bool)
            mask[:, monotone_index] = True
            self.register_buffer("_first_mask", mask, persistent=False)
            head_mask = torch.zeros(2, width, dtype=torch.bool)
            head_mask[0] = True
            self.register_buffer("_head_mask", head_mask, persistent=False)

    def _linears(self) -> list[nn.Linear]:
        """The trunk's linear layers, input first."""
        return [m for m in self.trunk if isinstance(m, nn.Linear)]

    def buffer_tensor(self, name: str) -> torch.Tensor:
        """A registered (non-persistent) buffer, typed."""
        return self.get_buffer(name)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.monotone_index is None:
            out = self.head(self.trunk(z))
            return out[:, 0], out[:, 1]
        x = z
        for k, lin in enumerate(self._linears()):
            if k == 0:  # only the delta column is sign-constrained
                w = torch.where(self.buffer_tensor("_first_mask"), lin.weight.abs(), lin.weight)
            else:
                w = lin.weight.abs()
            x = torch.tanh(nn.functional.linear(x, w, lin.bias))
        w_head = torch.where(self.buffer_tensor("_head_mask"), self.head.weight.abs(),
                             self.head.weight)  # fmt: skip
        out = nn.functional.linear(x, w_head, self.head.bias)
        return out[:, 0], out[:, 1]


def _init_linear(lin: nn.Linear, generator: torch.Generator) -> None:
    """``nn.Linear.reset_parameters`` drawing from ``generator``: weight Kaiming-uniform
    (``a = sqrt(5)``), bias uniform in ``+-1/sqrt(fan_in)``."""
    with torch.no_grad():
        nn.init.kaiming_uniform_(lin.weight, a=math.sqrt(5), generator=generator)
        fan_in = lin.weight.shape[1]
        bound = 1.0 / math.sqrt(fan_in) if fan_in > 0 else 0.0
        nn.init.uniform_(lin.bias, -bound, bound, generator=generator)


def member_outputs(
    net: ResidualNet, z: torch.Tensor, f: torch.Tensor, cfg: SciMLConfig
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mean ``mu``, variance proxy ``s2`` [kWh, kWh^2] and relative variance of one member.

    Notes
    -----
    Eq. ``residual``: ``mu = f + lambda f tanh(h)``; ``s2 = f^2 (softplus(v) + floor_rel) +
    floor_abs``.
    """
    h, v = net(z)
    mu = f + cfg.residual_cap * f * torch.tanh(h)
    rel_var = nn.functional.softplus(v) + cfg.var_floor_rel
    s2 = f * f * rel_var + cfg.var_floor_kwh2
    return mu, s2, rel_var


def new_member(
    n_inputs: int, cfg: SciMLConfig, seed: int, delta_index: int | None = None
) -> ResidualNet:
    """A freshly initialised member drawn from its own generator seeded with ``seed``.

    The global torch RNG is neither used nor changed. ``delta_index`` (the heating-degree
    column) is required when ``cfg.monotone_delta``.
    """
    return make_net(n_inputs, cfg, delta_index, torch.Generator().manual_seed(int(seed)))


def make_net(
    n_inputs: int,
    cfg: SciMLConfig,
    delta_index: int | None,
    generator: torch.Generator | None = None,
) -> ResidualNet:
    mono = None
    if cfg.monotone_delta:
        if delta_index is None:
            raise InputError("SciMLConfig", "monotone_delta", "needs the heating-degree column")
        mono = int(delta_index)
    return ResidualNet(n_inputs, cfg.hidden, cfg.n_layers, monotone_index=mono, generator=generator)
