"""Make an instance's EnergyPlus reference and Sci-ML ensemble when they are missing, once.

``wrbus solve``, ``frontier``, ``simulate`` and ``benchmark`` call :func:`ensure_model`: an energy
model that needs the reference (``physics_calibrated``, ``sciml``) gets it, and ``sciml`` gets its
ensemble, made on first use and cached.

Where the cache lives (:func:`energy_dirs`):

- default: inside the instance, ``DIR/energyplus/`` (reference) and ``DIR/energy_model/sciml/``
  (ensemble) -- the folders ``wrbus energyplus run`` and ``wrbus energy validate --install``
  write, and the ones shipped with the shipped instances;
- ``--cache CACHE``: ``CACHE/<name>-<hash>/energyplus/`` and ``.../energy_model/sciml/``, where
  ``<hash>`` is the first 16 hex digits of :func:`~wrbus_opt.instance.instance_hash` -- the hash
  of the instance's data files, which excludes these cache folders, so another instance (or the
  same folder with other data) never reads this one's cache, and making the cache does not change
  the hash a plan records.

The EnergyPlus weather file comes from the instance's ``epw_template`` when it has one, else from
:mod:`~wrbus_opt.energy.energyplus.epw_pvlib` (pvlib clear sky at the terminals' centroid). Which one is
recorded as ``epw_source`` in ``energyplus_run.json``, in ``energy_validation.json`` and in plan
provenance (:func:`energy_provenance`).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wrbus_opt.energy.registry import energy_dirs
from wrbus_opt.errors import InputError

VALIDATION_DIR = Path("energy_model") / "validation"
PVLIB_TEMPLATE_NAME = "pvlib_template.epw.gz"
NEEDS_REFERENCE = ("physics_calibrated", "sciml")


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)






def replace_tree(src: Path, dst: Path) -> None:
    """Copy folder ``src`` to ``dst`` atomically (staged beside it, then renamed)."""
    from wrbus_opt.instance import replace_dir

    dst.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    shutil.rmtree(stage)
    shutil.copytree(src, stage)
    replace_dir(stage, dst)


def _gzip_in_place(path: Path) -> Path:
    import gzip

    from wrbus_opt.io import write_bytes_atomic

    target = write_bytes_atomic(path.with_name(path.name + ".gz"),
                                gzip.compress(path.read_bytes(), 9, mtime=0))  # fmt: skip
    path.unlink()
    return target


def run_reference(inst: Any, outdir: str | Path, year: int | None = None):
    """Run the annual EnergyPlus reference of ``inst`` into ``outdir`` (the instance's EPW
    template, else a pvlib clear-sky EPW); return the :class:`EnergyPlusResult`."""
    from wrbus_opt.data.weather.complete import fill_from_climatology
    from wrbus_opt.energy.energyplus.epw_pvlib import (
        EPW_SOURCE_PVLIB,
        instance_site,
        write_pvlib_template,
    )
    from wrbus_opt.energy.energyplus.reference import (
        RUN_JSON_NAME,
        bus_cabin_spec_from_params,
        choose_reference_year,
        energyplus_reference,
    )

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    spec = bus_cabin_spec_from_params(inst.params)
    name = inst.meta.get("epw_template")
    location = None
    if name:
        template = Path(inst.path) / str(name)
        source = f"template {name}"
        if inst.meta.get("epw_template_source"):
            source += f" ({inst.meta['epw_template_source']})"
    else:
        site = instance_site(inst)
        if year is None:  # RH/wind gaps take the climatology, so coverage is the temperature's
            year = choose_reference_year(fill_from_climatology(inst.weather, inst.timezone),
                                         utc_offset_h=site.utc_offset_h)  # fmt: skip
        template = write_pvlib_template(outdir / PVLIB_TEMPLATE_NAME.removesuffix(".gz"),
                                        inst.weather, year, site, inst.name)  # fmt: skip
        template = _gzip_in_place(template)
        location = site.location(inst.name)
        source = (f"{EPW_SOURCE_PVLIB} (site {site.latitude_deg:.4f}, {site.longitude_deg:.4f}, "
                  f"{site.elevation_m:g} m; clear sky unscaled: the record has no cloud field)")  # fmt: skip
    result = energyplus_reference(inst.weather, template, outdir, spec=spec, year=year,
                                  location=location)  # fmt: skip
    _gzip_in_place(outdir / "reference.epw")
    run_json = outdir / RUN_JSON_NAME
    meta = json.loads(run_json.read_text(encoding="utf-8"))
    meta["epw_source"] = source
    run_json.write_text(json.dumps(meta, indent=2), encoding="utf-8")
    return result


def epw_source(reference_dir: str | Path) -> str | None:
    """The ``epw_source`` of a cached reference; references from before it was recorded were
    always made from the instance's template."""
    run = Path(reference_dir) / "energyplus_run.json"
    if not run.is_file():
        return None
    return json.loads(run.read_text(encoding="utf-8")).get("epw_source", "template (epw_template)")


def ensure_reference(inst: Any, cache: str | Path | None = None,
                     say: Callable[[str], None] = _stderr) -> Path:  # fmt: skip
    """The folder of ``inst``'s EnergyPlus reference, running EnergyPlus first when missing."""
    from wrbus_opt.energy.energyplus.reference import HOURLY_NAME

    dirs = energy_dirs(inst, cache)
    if (dirs.reference / HOURLY_NAME).is_file():
        return dirs.reference
    say(f"wrbus: no EnergyPlus reference for {inst.path}: running EnergyPlus (once; cached in "
        f"{dirs.reference})")  # fmt: skip
    stage = Path(tempfile.mkdtemp(prefix=".energyplus.", dir=_mkdir(dirs.root)))
    try:
        result = run_reference(inst, stage)
        shutil.rmtree(stage / "energyplus_out", ignore_errors=True)
        replace_tree(stage, dirs.reference)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    print(f"  EnergyPlus {result.energyplus_version}: {len(result.hourly)} h in "
          f"{result.elapsed_s:.1f} s ({epw_source(dirs.reference)})", file=sys.stderr)  # fmt: skip
    return dirs.reference


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def train_sciml(inst: Any, reference_dir: str | Path, out: str | Path,
                max_epochs: int | None = None, model_dir: str | None = "sciml_model"):  # fmt: skip
    """Validate every energy model on the reference in ``reference_dir`` and train the Sci-ML
    ensemble into ``out/model_dir`` (:func:`~wrbus_opt.energy.validation.validate.validate_energy`)."""
    from wrbus_opt.data.weather import standard_offset
    from wrbus_opt.energy.energyplus.reference import load_energyplus_reference
    from wrbus_opt.energy.registry import service_hours_of
    from wrbus_opt.energy.sciml.net import SciMLConfig
    from wrbus_opt.energy.validation.reference import weather_for_reference
    from wrbus_opt.energy.validation.validate import JSON_NAME, validate_energy

    if max_epochs is not None and max_epochs < 1:
        raise InputError("--max-epochs", None, f"expected a positive integer, got {max_epochs}")
    config = SciMLConfig() if max_epochs is None else SciMLConfig(max_epochs=int(max_epochs))
    ref = load_energyplus_reference(Path(reference_dir))
    offset_h = standard_offset(inst.timezone).total_seconds() / 3600.0
    weather = weather_for_reference(inst.model_weather, ref["time_local_standard"], offset_h)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = validate_energy(
        ref, inst.params, out, seed=int(inst.params.seed), weather=weather,
        service_hours=service_hours_of(reference_dir), config=config, model_dir=model_dir,
    )  # fmt: skip
    doc_path = out / JSON_NAME
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    doc["epw_source"] = epw_source(reference_dir)
    doc["reference_dir"] = str(reference_dir)
    doc_path.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return result


def ensure_sciml(inst: Any, cache: str | Path | None = None, max_epochs: int | None = None,
                 say: Callable[[str], None] = _stderr) -> Path:  # fmt: skip
    """The folder of ``inst``'s Sci-ML ensemble, making the reference and training it first when
    missing (the validation tables go to ``energy_model/validation/`` beside it)."""
    from wrbus_opt.energy.energyplus.reference import HOURLY_NAME

    dirs = energy_dirs(inst, cache)
    if dirs.sciml.is_dir():
        return dirs.sciml
    what = "" if (dirs.reference / HOURLY_NAME).is_file() else "running EnergyPlus and "
    say(f"wrbus: no Sci-ML ensemble for {inst.path}: {what}training it (once; cached in "
        f"{dirs.root / 'energy_model'})")  # fmt: skip
    reference = ensure_reference(inst, cache, say=lambda _line: None)
    stage = Path(tempfile.mkdtemp(prefix=".validation.", dir=_mkdir(dirs.sciml.parent)))
    try:
        train_sciml(inst, reference, stage, max_epochs=max_epochs)
        replace_tree(stage / "sciml_model", dirs.sciml)
        shutil.rmtree(stage / "sciml_model")
        replace_tree(stage, dirs.root / VALIDATION_DIR)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return dirs.sciml


def ensure_model(inst: Any, name: str, cache: str | Path | None = None,
                 max_epochs: int | None = None) -> Any:  # fmt: skip
    """The energy model ``name`` of ``inst``, its reference and ensemble made first if needed."""
    from wrbus_opt.energy.registry import MODEL_NAMES, load_energy_model

    if name not in MODEL_NAMES:
        raise InputError("--model", None, f"unknown energy model {name!r}; expected {MODEL_NAMES}")
    if name == "sciml":
        ensure_sciml(inst, cache, max_epochs=max_epochs)
    elif name in NEEDS_REFERENCE:
        ensure_reference(inst, cache)
    return load_energy_model(inst, name, cache=cache)


def _tree_sha256(folder: Path) -> str | None:
    if not folder.is_dir():
        return None
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        rel = path.relative_to(folder).as_posix()
        if rel.startswith("energyplus_out/"):
            continue
        digest.update(rel.encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def energy_provenance(inst: Any, name: str, cache: str | Path | None = None) -> dict[str, Any]:
    """What fed the energy model ``name``: the cache folders, the EPW source and content hashes
    of the reference and ensemble (the instance hash does not cover these caches)."""
    if inst.path is None:
        return {}
    dirs = energy_dirs(inst, cache)
    doc: dict[str, Any] = {"energy_cache": str(dirs.root)}
    if name in NEEDS_REFERENCE:
        doc["epw_source"] = epw_source(dirs.reference)
        doc["reference_sha256"] = _tree_sha256(dirs.reference)
    if name == "sciml":
        doc["sciml_sha256"] = _tree_sha256(dirs.sciml)
    return doc
