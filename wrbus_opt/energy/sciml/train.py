"""Training one Sci-ML member (paper eq. ``loss``): training tensors, the loss, full-batch Adam
with early stopping, and the deterministic torch settings it runs under.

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
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from wrbus_opt.energy.sciml.ensemble import MEMBER_FORMAT
from wrbus_opt.energy.sciml.net import ResidualNet, SciMLConfig, member_outputs, new_member
from wrbus_opt.errors import InputError

TRAIN_THREADS = 1
"""Intra-op threads during training (:func:`deterministic_torch`)."""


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
