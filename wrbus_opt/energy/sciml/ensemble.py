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

This module holds the trained ensemble (:class:`SciMLEnsemble`, eqs. ``ens_mean``/``ens_var``)
and its files (:meth:`SciMLEnsemble.save`, :func:`load_sciml`). Members and their network are in
:mod:`wrbus_opt.energy.sciml.net`, training in :mod:`wrbus_opt.energy.sciml.train`, fitting an
ensemble and model selection in :mod:`wrbus_opt.energy.sciml.fit`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wrbus_opt.energy.sciml.features import (
    FeatureScaling,
    FeatureSet,
    hourly_features,
    scaling_from_dict,
)
from wrbus_opt.energy.sciml.net import ResidualNet, SciMLConfig, make_net, member_outputs
from wrbus_opt.errors import InputError
from wrbus_opt.io import json_default, write_npz_atomic, write_with

MODEL_JSON = "sciml.json"
MEMBER_FORMAT = "npz"
"""Member file format written by :meth:`SciMLEnsemble.save` (records without a
``member_format`` hold ``torch.save`` ``.pt`` state dicts and still load)."""


Z_90 = 1.6448536269514722  # standard-normal 95th percentile: central 90 % interval


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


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
        net = make_net(len(scaling.names), cfg, scaling.delta_index)
        member = _member_path(folder, m, member_format)
        try:
            net.load_state_dict(_load_member_state(member, member_format))
        except (OSError, RuntimeError, ValueError, zipfile.BadZipFile) as exc:
            raise InputError(member, None, f"cannot load member: {exc}") from exc
        net.eval()
        nets.append(net)
    return SciMLEnsemble(cfg, scaling, tuple(nets), seeds, record.get("provenance", {}))
