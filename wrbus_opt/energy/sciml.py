"""Physics-anchored Sci-ML residual ensemble (paper section "Physics-anchored Sci-ML residual
ensemble", eqs. ``residual``, ``loss``, ``ens_mean``, ``ens_var``).

Each member ``m`` corrects the lumped physics backbone ``f`` (hourly cabin thermal demand
[kWh], ``f >= 0``) by a bounded multiplicative residual and carries a variance head::

    mu_m  = f + lambda * f * tanh(h_m(z)) = f * g_m(z),  g_m = 1 + lambda tanh(h_m)
    s2_m  = f**2 * (softplus(v_m(z)) + floor_rel) + floor_abs   (variance proxy)

so ``|mu_m - f| <= lambda * f`` for any weights. Training minimises the Gaussian negative
log-likelihood (mean and variance members, Lakshminarayanan et al. 2017) plus
``lambda_wd * ||phi||^2`` (eq. ``loss``). The five members (fixed seeds) combine by eqs.
``ens_mean``/``ens_var``.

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

Reproducible training
---------------------
The same seed on the same machine gives byte-identical members. Every member draws its initial
weights from its own :class:`torch.Generator` seeded with ``seed + m`` (the global torch RNG is
never used), training is full batch (no shuffling, no dropout) and runs inside
:func:`deterministic_torch` (one intra-op thread, ``torch.use_deterministic_algorithms``; both
restored afterwards), and :meth:`SciMLEnsemble.save` writes each member as an ``.npz`` archive
with fixed entry order and time stamps (``torch.save`` embeds the temporary file's name and a
per-call serialisation id, so two saves of equal weights differed in bytes). Across machines
the float32 kernels differ (MKL and ATen pick AVX2 or AVX-512 code, and a different thread count
splits the reductions differently), and the early-stopping epoch can move by one or more; the
training environment (seed, torch version, threads, deterministic flag, CPU capability) is
therefore saved with the ensemble.

Deviation from the paper, documented: eq. ``loss`` writes a squared-error data term; the
project's issue asks for mean + variance members, so the data term here is the Gaussian NLL.
The variance proxy is relative to ``f`` (plus a tiny absolute floor that only keeps the NLL
finite where ``f = 0``), so that the learned relative uncertainty carries over to any leg: the
:meth:`SciMLEnsemble.cabin_factor` variance is ``s2/f**2`` without the absolute floor.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from wrbus_opt.energy.features import (
    FeatureScaling,
    FeatureSet,
    hourly_features,
    scaling_from_dict,
)
from wrbus_opt.errors import InputError
from wrbus_opt.io import json_default, write_npz_atomic, write_with

MODEL_JSON = "sciml.json"
MEMBER_FORMAT = "npz"
"""Member file format written by :meth:`SciMLEnsemble.save` (records without a
``member_format`` hold ``torch.save`` ``.pt`` state dicts and still load)."""
TRAIN_THREADS = 1
"""Intra-op threads during training (:func:`deterministic_torch`)."""
Z_90 = 1.6448536269514722  # standard-normal 95th percentile: central 90 % interval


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


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


@contextlib.contextmanager
def deterministic_torch(n_threads: int = TRAIN_THREADS) -> Iterator[None]:
    """Run the body with ``n_threads`` intra-op threads and torch's deterministic algorithms.

    The previous thread count and deterministic-mode setting (incl. ``warn_only``) are
    restored on exit, also after an exception.

    Notes
    -----
    The intra-op thread count decides how reductions are split, so it changes float32 results
    (measured on the Durham reference, first member of the chosen configuration: 1, 2 and 4
    threads stop at epochs 599, 586 and 598). The inter-op pool is not used by eager
    full-batch training and can only be sized once per process, before any parallel work, so
    it is recorded (:func:`training_environment`) but not changed here.
    """
    old_threads = torch.get_num_threads()
    old_det = torch.are_deterministic_algorithms_enabled()
    old_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.set_num_threads(int(n_threads))
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(old_det, warn_only=old_warn)
        torch.set_num_threads(old_threads)


def training_environment(seed: int) -> dict[str, Any]:
    """What decides the bits of a training run, read from the current torch state.

    Returns
    -------
    dict
        ``seed``, ``torch`` version, ``threads`` and ``interop_threads``,
        ``deterministic_algorithms``, ``cpu_capability`` (ATen's kernel ISA),
        ``member_format``.
    """
    return {
        "seed": int(seed),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "interop_threads": torch.get_num_interop_threads(),
        "deterministic_algorithms": torch.are_deterministic_algorithms_enabled(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "member_format": MEMBER_FORMAT,
    }


def new_member(
    n_inputs: int, cfg: SciMLConfig, seed: int, delta_index: int | None = None
) -> ResidualNet:
    """A freshly initialised member drawn from its own generator seeded with ``seed``.

    The global torch RNG is neither used nor changed. ``delta_index`` (the heating-degree
    column) is required when ``cfg.monotone_delta``.
    """
    return _make_net(n_inputs, cfg, delta_index, torch.Generator().manual_seed(int(seed)))


def _make_net(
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


@dataclass(frozen=True)
class TrainingData:
    """Tensors of one training or validation split.

    Attributes
    ----------
    z : torch.Tensor
        (N, F) float32 normalised features.
    f, f_pert, y : torch.Tensor [kWh]
        (N,) backbone at the hour's temperature, backbone at the heating degree raised by
        ``mono_eps_k`` (temperature ``min(T, T_set) - eps``), reference target.
    """

    z: torch.Tensor
    f: torch.Tensor
    f_pert: torch.Tensor
    y: torch.Tensor


def training_data(
    z: np.ndarray, f_kwh: np.ndarray, f_pert_kwh: np.ndarray, y_kwh: np.ndarray
) -> TrainingData:
    """Float32 tensors of one split (see :class:`TrainingData`)."""

    def t(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32))

    f = np.asarray(f_kwh, dtype=float)
    if np.any(f < 0) or np.any(np.asarray(f_pert_kwh) < 0):
        raise InputError("backbone", None, "physics backbone f must be >= 0")
    return TrainingData(t(z), t(f), t(f_pert_kwh), t(y_kwh))


def _nll(mu: torch.Tensor, s2: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return 0.5 * (torch.log(s2) + (y - mu) ** 2 / s2).mean()


def member_loss(
    net: ResidualNet,
    data: TrainingData,
    cfg: SciMLConfig,
    delta_index: int,
    delta_shift: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Training loss and its NLL part for one member.

    Parameters
    ----------
    delta_index : int
        Column of the heating degree in ``data.z``.
    delta_shift : float
        Shift of that normalised column equal to ``mono_eps_k`` kelvin
        (``mono_eps_k / scale_delta``); ``data.f_pert`` is the backbone at the same shift.

    Notes
    -----
    Eq. ``loss`` with the Gaussian NLL as data term:
    ``NLL + lambda_wd ||phi||^2 + lambda_mono mean([-(mu(delta+eps) - mu(delta))/eps]_+^2)``.
    With ``cfg.monotone_delta`` the last term is identically zero (``f`` and ``g`` both
    non-decreasing in ``delta``) and is not evaluated.
    """
    mu, s2, _ = member_outputs(net, data.z, data.f, cfg)
    nll = _nll(mu, s2, data.y)
    loss = nll
    if cfg.lambda_wd > 0:
        loss = loss + cfg.lambda_wd * sum((p * p).sum() for p in net.parameters())
    if cfg.lambda_mono > 0 and not cfg.monotone_delta:
        z_pert = data.z.clone()
        z_pert[:, delta_index] += delta_shift
        mu_pert, _, _ = member_outputs(net, z_pert, data.f_pert, cfg)
        slope = (mu_pert - mu) / cfg.mono_eps_k
        loss = loss + cfg.lambda_mono * (torch.relu(-slope) ** 2).mean()
    return loss, nll


@dataclass(frozen=True)
class MemberFit:
    """Outcome of training one member: weights at the best validation NLL."""

    state: dict[str, torch.Tensor]
    best_epoch: int
    best_val_nll: float
    epochs_run: int


def train_member(
    train: TrainingData,
    val: TrainingData,
    cfg: SciMLConfig,
    seed: int,
    delta_index: int,
    delta_shift: float,
) -> MemberFit:
    """Full-batch Adam with early stopping on the validation NLL.

    Runs inside :func:`deterministic_torch`; the member is initialised by :func:`new_member`
    with ``seed``, so the same inputs and seed give bit-identical weights on one machine.
    """
    with deterministic_torch():
        net = new_member(train.z.shape[1], cfg, seed, delta_index)
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        best = (math.inf, 0, {k: v.clone() for k, v in net.state_dict().items()})
        epoch = 0
        for epoch in range(1, cfg.max_epochs + 1):
            opt.zero_grad()
            loss, _ = member_loss(net, train, cfg, delta_index, delta_shift)
            loss.backward()
            opt.step()
            with torch.no_grad():
                mu, s2, _ = member_outputs(net, val.z, val.f, cfg)
                val_nll = float(_nll(mu, s2, val.y))
            if val_nll < best[0] - 1e-7:
                best = (val_nll, epoch, {k: v.clone() for k, v in net.state_dict().items()})
            elif epoch - best[1] >= cfg.patience:
                break
    return MemberFit(best[2], best[1], best[0], epoch)


@dataclass(frozen=True)
class EnsemblePrediction:
    """Ensemble output over N hours [kWh, kWh^2].

    Attributes
    ----------
    mean, var : numpy.ndarray
        (N,) eqs. ``ens_mean`` and ``ens_var``.
    member_mean, member_var : numpy.ndarray
        (M, N) per-member ``mu`` and ``s2``.
    """

    mean: np.ndarray
    var: np.ndarray
    member_mean: np.ndarray
    member_var: np.ndarray

    def interval(self, z: float = Z_90) -> tuple[np.ndarray, np.ndarray]:
        """Gaussian interval ``mean -/+ z sd``, lower end truncated at 0 (default: 90 %)."""
        sd = np.sqrt(self.var)
        return np.maximum(self.mean - z * sd, 0.0), self.mean + z * sd


def combine_members(member_mean: np.ndarray, member_var: np.ndarray) -> tuple[np.ndarray, ...]:
    """Ensemble mean and variance of (M, N) member means and variances.

    Notes
    -----
    Eqs. ``ens_mean``/``ens_var``: ``mu_bar = mean_m mu_m``,
    ``sigma^2 = mean_m [s2_m + (mu_m - mu_bar)^2]``.
    """
    mm = np.asarray(member_mean, dtype=float)
    mv = np.asarray(member_var, dtype=float)
    mean = mm.mean(axis=0)
    var = (mv + (mm - mean) ** 2).mean(axis=0)
    return mean, var


@dataclass(frozen=True)
class SciMLEnsemble:
    """A trained ensemble; implements the ``EnergyModel`` protocol (``cabin_factor``).

    Attributes
    ----------
    config : SciMLConfig
    scaling : FeatureScaling
        Feature normalisation fitted on the training rows.
    nets : tuple[ResidualNet, ...]
        The M members (eval mode).
    seeds : tuple[int, ...]
    provenance : Mapping
        Training record (epochs, validation NLL, n_train ...), saved with the model.
    name : str
        Label used in reports (``EnergyModel`` protocol).
    """

    config: SciMLConfig
    scaling: FeatureScaling
    nets: tuple[ResidualNet, ...]
    seeds: tuple[int, ...]
    provenance: Mapping[str, Any] = field(default_factory=dict)
    name: str = "sciml"

    @property
    def n_members(self) -> int:
        return len(self.nets)

    def _raw_outputs(self, z: np.ndarray, f_kwh: np.ndarray) -> tuple[np.ndarray, ...]:
        zt = torch.as_tensor(np.ascontiguousarray(z, dtype=np.float32))
        ft = torch.as_tensor(np.ascontiguousarray(f_kwh, dtype=np.float32).reshape(-1))
        mus, s2s, rels = [], [], []
        with torch.no_grad(), _torch_threads(1):
            for net in self.nets:
                mu, s2, rel = member_outputs(net, zt, ft, self.config)
                mus.append(mu.double().numpy())
                s2s.append(s2.double().numpy())
                rels.append(rel.double().numpy())
        return np.stack(mus), np.stack(s2s), np.stack(rels)

    def predict(self, z: np.ndarray, f_kwh: np.ndarray) -> EnsemblePrediction:
        """Ensemble prediction for normalised features ``z`` (N, F) and backbone ``f`` (N,)."""
        mm, mv, _ = self._raw_outputs(z, f_kwh)
        mean, var = combine_members(mm, mv)
        return EnsemblePrediction(mean, var, mm, mv)

    def features(
        self, temp_c: Any, rh_pct: Any | None, wind_ms: Any | None, time_local: Any
    ) -> FeatureSet:
        """Covariates with the stored scaling (RH/wind ignored if the model was trained
        without them)."""
        names = self.scaling.names
        return hourly_features(
            temp_c,
            rh_pct if "rh_pct" in names else None,
            wind_ms if "wind_ms" in names else None,
            time_local,
            scaling=self.scaling,
        )

    def cabin_factor(
        self, temp_c: Any, rh_pct: Any, wind_ms: Any, hour_local: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """Multiplicative correction of the physics cabin thermal demand per member.

        Returns
        -------
        mean, var : numpy.ndarray
            (M, H): ``mu_m / f = 1 + lambda tanh(h_m)`` and ``s2_m / f^2`` without the absolute
            floor (``softplus(v_m) + floor_rel``). Neither depends on ``f``, so the factor
            applies to the physics demand of any leg.
        """
        fs = self.features(temp_c, rh_pct, wind_ms, hour_local)
        ones = np.ones(fs.z.shape[0])
        mm, _, rel = self._raw_outputs(fs.z, ones)
        return mm, rel

    def save(self, folder: Path) -> Path:
        """Write ``sciml.json`` and ``member_<m>.npz`` (state dicts) into ``folder``,
        atomically per file; equal ensembles give byte-identical files.

        Member files of an earlier save that are not part of this ensemble (other indices, or
        ``.pt`` files) are removed, so the folder holds exactly one ensemble.
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        written = set()
        for m, net in enumerate(self.nets):
            path = _member_path(folder, m, MEMBER_FORMAT)
            write_npz_atomic(path, _state_arrays(net))
            written.add(path.name)
        record = {
            "config": dataclasses.asdict(self.config),
            "scaling": self.scaling.to_dict(),
            "seeds": list(self.seeds),
            "n_inputs": len(self.scaling.names),
            "member_format": MEMBER_FORMAT,
            "provenance": dict(self.provenance),
        }
        text = json.dumps(record, indent=2, sort_keys=True, default=json_default)
        write_with(folder / MODEL_JSON, lambda p: Path(p).write_text(text, encoding="utf-8"))
        _remove_stale_members(folder, written)
        return folder / MODEL_JSON


def _member_path(folder: Path, m: int, member_format: str) -> Path:
    return Path(folder) / f"member_{m}.{member_format}"


def _state_arrays(net: ResidualNet) -> dict[str, np.ndarray]:
    """The member's state dict as numpy arrays, in the state dict's (fixed) order."""
    return {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}


def _remove_stale_members(folder: Path, keep: set[str]) -> None:
    """Delete ``member_*.pt`` / ``member_*.npz`` files of ``folder`` not named in ``keep``."""
    for path in sorted(folder.glob("member_*")):
        if path.suffix in (".pt", ".npz") and path.name not in keep:
            path.unlink()


def _load_member_state(path: Path, member_format: str) -> dict[str, torch.Tensor]:
    """State dict of one member file (``npz`` as saved now, ``pt`` as saved before)."""
    if member_format == "pt":
        return torch.load(path, weights_only=True)
    with np.load(path, allow_pickle=False) as data:
        return {k: torch.from_numpy(np.array(data[k])) for k in data.files}


def load_sciml(folder: Path) -> SciMLEnsemble:
    """Load an ensemble written by :meth:`SciMLEnsemble.save`."""
    folder = Path(folder)
    path = folder / MODEL_JSON
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        # records written before ``monotone_delta`` existed hold unconstrained members
        cfg = SciMLConfig(**{"monotone_delta": False, **record["config"]})
        scaling = scaling_from_dict(record["scaling"])
        seeds = tuple(int(s) for s in record["seeds"])
        member_format = str(record.get("member_format", "pt"))
    except FileNotFoundError as exc:
        raise InputError(path, None, "no saved Sci-ML ensemble here") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, None, f"malformed Sci-ML model record: {exc}") from exc
    if member_format not in ("pt", "npz"):
        raise InputError(path, "member_format", f"unknown member format {member_format!r}")
    nets = []
    for m in range(len(seeds)):
        net = _make_net(len(scaling.names), cfg, scaling.delta_index)
        member = _member_path(folder, m, member_format)
        try:
            net.load_state_dict(_load_member_state(member, member_format))
        except (OSError, RuntimeError, ValueError, zipfile.BadZipFile) as exc:
            raise InputError(member, None, f"cannot load member: {exc}") from exc
        net.eval()
        nets.append(net)
    return SciMLEnsemble(cfg, scaling, tuple(nets), seeds, record.get("provenance", {}))


def fit_sciml(
    features: FeatureSet,
    f_kwh: np.ndarray,
    f_pert_kwh: np.ndarray,
    y_kwh: np.ndarray,
    fit_mask: np.ndarray,
    val_mask: np.ndarray,
    config: SciMLConfig,
) -> SciMLEnsemble:
    """Train ``config.n_members`` members on ``fit_mask`` rows, early-stopped on ``val_mask``.

    Parameters
    ----------
    features : FeatureSet
        Covariates of all N rows (scaling fitted on the training rows).
    f_kwh, f_pert_kwh : numpy.ndarray [kWh]
        (N,) backbone at ``T`` and at ``min(T, T_set) - config.mono_eps_k``.
    y_kwh : numpy.ndarray [kWh]
        (N,) reference heating energy.
    fit_mask, val_mask : numpy.ndarray of bool
        Disjoint training and early-stopping rows.
    """
    fit_mask = np.asarray(fit_mask, bool)
    val_mask = np.asarray(val_mask, bool)
    if (fit_mask & val_mask).any() or not fit_mask.any() or not val_mask.any():
        raise InputError("fit_sciml", "masks", "need disjoint, non-empty fit and val rows")
    tr = training_data(features.z[fit_mask], f_kwh[fit_mask], f_pert_kwh[fit_mask], y_kwh[fit_mask])
    va = training_data(features.z[val_mask], f_kwh[val_mask], f_pert_kwh[val_mask], y_kwh[val_mask])
    shift = config.mono_eps_k * features.delta_scale
    seeds = tuple(config.seed + m for m in range(config.n_members))
    nets, record = [], []
    with deterministic_torch():
        environment = training_environment(config.seed)
        for s in seeds:
            fit = train_member(tr, va, config, s, features.delta_index, shift)
            net = _make_net(features.z.shape[1], config, features.delta_index)
            net.load_state_dict(fit.state)
            net.eval()
            nets.append(net)
            record.append(
                {
                    "seed": s,
                    "best_epoch": fit.best_epoch,
                    "epochs_run": fit.epochs_run,
                    "best_val_nll": fit.best_val_nll,
                }
            )
    prov = {
        "n_fit": int(fit_mask.sum()),
        "n_val": int(val_mask.sum()),
        "members": record,
        "training": environment,
    }
    return SciMLEnsemble(config, features.scaling, tuple(nets), seeds, prov)


def select_hyperparameters(
    features: FeatureSet,
    f_kwh: np.ndarray,
    f_pert_kwh: np.ndarray,
    y_kwh: np.ndarray,
    fit_mask: np.ndarray,
    val_mask: np.ndarray,
    base: SciMLConfig,
    grid: Sequence[Mapping[str, Any]],
) -> tuple[SciMLConfig, list[dict[str, Any]]]:
    """Pick the grid point with the lowest validation RMSE of a single member (seed
    ``base.seed``).

    The validation rows must lie inside the training support (the caller's responsibility:
    ``T >= -2 degC`` in the validation protocol); the cold tail is never used.

    Returns
    -------
    best : SciMLConfig
        ``base`` with the winning grid values (``n_members`` of ``base``).
    table : list of dict
        Per grid point: its values, ``val_rmse_kwh``, ``val_nll``, ``best_epoch``.
    """
    if not grid:
        return base, []
    table = []
    for point in grid:
        cfg = dataclasses.replace(base, n_members=1, **dict(point))
        ens = fit_sciml(features, f_kwh, f_pert_kwh, y_kwh, fit_mask, val_mask, cfg)
        pred = ens.predict(features.z[val_mask], f_kwh[val_mask])
        rmse = float(np.sqrt(np.mean((pred.mean - y_kwh[val_mask]) ** 2)))
        member = ens.provenance["members"][0]
        table.append(
            {
                **dict(point),
                "val_rmse_kwh": rmse,
                "val_nll": member["best_val_nll"],
                "best_epoch": member["best_epoch"],
            }
        )
    best = min(range(len(grid)), key=lambda i: (table[i]["val_rmse_kwh"], i))
    return dataclasses.replace(base, **dict(grid[best])), table
