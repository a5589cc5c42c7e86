"""The one verified loader of a run directory's trained state.

A run directory is untrusted input. :func:`trained_tensors` gives the weights of a run
only once they are checked: ``config.json`` a regular, bounded file that
:func:`biodream.core.config.build_config` accepts; the checkpoint's checksum over its tensors
and metadata and the hash of the config it was made with
(:func:`biodream.run.training.read_checkpoint`); ``weights.safetensors`` the file ``DONE``
holds the checksum of, or else tensor for tensor the final checkpoint's; every learned
tensor of the shape the config gives, and finite. Anything else is a :class:`RunError` in
one line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from biodream.core.config import Config
from biodream.core.networks import STATE_TENSORS
from biodream.run.directory import CONFIG_LIMIT, config_hash, file_sha256, load_tensors, read_config
from biodream.run.safe_io import RunError, read_text

WEIGHTS, CHECKPOINT = "weights.safetensors", "checkpoint/state.safetensors"


def _done_checksums(run_dir: Path) -> dict:
    if not os.path.lexists(run_dir / "DONE"):
        return {}
    try:
        text = read_text(run_dir / "DONE", CONFIG_LIMIT).strip()
        saved = json.loads(text) if text else {}
    except (RunError, ValueError):
        raise RunError(f"{run_dir}/DONE: damaged (not the record of a finished run)") from None
    return saved if isinstance(saved, dict) else {}


def trained_tensors(run_dir: Path | str, cfg: Config | None = None) -> tuple[dict, str]:
    """The verified trained tensors of ``run_dir`` (all realizations) and the name of the
    file they come from: ``weights.safetensors`` when there, else the last checkpoint."""
    from biodream.run.training import read_checkpoint

    run_dir = Path(run_dir)
    cfg = read_config(run_dir) if cfg is None else cfg
    ckpt: dict[str, torch.Tensor] | None = None
    meta: dict[str, str] = {}
    if os.path.lexists(run_dir / CHECKPOINT):
        ckpt, meta = read_checkpoint(run_dir)
    if os.path.lexists(run_dir / WEIGHTS):
        t, _ = load_tensors(run_dir / WEIGHTS)
        check_shapes(t, cfg, f"{run_dir}/{WEIGHTS}")
        done = _done_checksums(run_dir)
        if done.get(WEIGHTS) is not None:
            if done[WEIGHTS] != file_sha256(run_dir / WEIGHTS):
                raise RunError(f"{run_dir}/{WEIGHTS}: damaged (checksum mismatch with DONE)")
            if done.get("config_sha256", config_hash(run_dir)) != config_hash(run_dir):
                raise RunError(f"{run_dir}/config.json: edited since the run finished; refused")
        elif ckpt is not None and int(meta["games_done"]) == cfg.games:
            for k, v in t.items():
                if k not in ckpt or not torch.equal(ckpt[k], v):
                    raise RunError(
                        f"{run_dir}/{WEIGHTS}: {k} differs from the final checkpoint; damaged"
                    )
        else:
            raise RunError(
                f"{run_dir}/{WEIGHTS}: nothing to verify it against (no DONE checksum, no "
                "final checkpoint); refused"
            )
        source = WEIGHTS
    elif ckpt is not None:
        t, source = ckpt, CHECKPOINT
    else:
        raise RunError(f"{run_dir}: no trained weights yet (weights.safetensors or checkpoint/)")
    check_shapes(t, cfg, f"{run_dir}/{source}")
    return t, source


def check_shapes(t: dict[str, torch.Tensor], cfg: Config, where: str) -> None:
    """Every learned tensor there, (B, ...) with B the run's realizations and N, K, D as
    the other tensors of its module say, and finite: else RunError naming it."""
    B = cfg.realizations
    sizes = {"agent": cfg.agent.N, "model": cfg.model.N}
    for mod, names in STATE_TENSORS.items():
        for n in names:
            key = f"{mod}.{n}"
            if key not in t:
                raise RunError(f"{where}: no {key}; damaged")
            v = t[key]
            if v.ndim < 2 or v.shape[0] != B:
                raise RunError(f"{where}: {key} has shape {tuple(v.shape)}; damaged")
            if n == "W" and tuple(v.shape) != (B, sizes[mod], sizes[mod]):
                raise RunError(
                    f"{where}: {key} has shape {tuple(v.shape)}, the config's N is {sizes[mod]}"
                )
            if not v.is_floating_point() or not bool(torch.isfinite(v).all()):
                raise RunError(f"{where}: {key} is not finite (NaN or inf); damaged")
