"""Ship a trained control network: a run's newest checkpoint -> ``models/weights/<algo>.pt`` (fp16).

The shipped file holds the online network alone (no optimiser, no replay) in fp16, about a tenth of a
checkpoint without its replay, and records where it came from (run, env steps, updates, seed) so
``models/weights/README.md`` can say exactly how it was made. It loads back as fp32 through
:func:`models.control.checkpoints.load_policy` with ``weights_only=True``.
"""

from __future__ import annotations

from pathlib import Path

from models.control.checkpoints import checkpoint_dirs, export_policy, load_checkpoint, load_policy
from models.control.errors import CheckpointError
from models.shipped import WEIGHTS_DIR


def ship_policy(source: Path, algo: str | None = None, dest: Path | None = None, half: bool = True) -> Path:
    """Export the online network of ``source`` (a run folder, a checkpoint folder or ``state.pt``)."""
    ckpt_path = source
    if source.is_dir() and not (source / "state.pt").exists():
        found = checkpoint_dirs(source)
        if not found:
            raise CheckpointError(f"{source} holds no training checkpoint (expected {source}/checkpoints/step_*)")
        ckpt_path = found[-1]
    data = load_checkpoint(ckpt_path)
    name = str(data["algo"])
    if algo is not None and algo != name:
        raise CheckpointError(f"{ckpt_path} holds a {name!r} network, but {algo!r} was asked for")
    network = load_policy(ckpt_path, algo=name)
    progress = data.get("progress", {})
    train_cfg = data.get("train_config", {})
    extra = {
        "env_steps": int(progress.get("env_step", -1)),
        "episodes": int(progress.get("episode", -1)),
        "updates": int(data.get("updates", -1)),
        "seed": int(train_cfg.get("seed", -1)),
        "source": str(ckpt_path),
    }
    out = dest or WEIGHTS_DIR / f"{name}.pt"
    out.parent.mkdir(parents=True, exist_ok=True)
    export_policy(network, out, half=half, extra=extra)
    return out


__all__ = ["WEIGHTS_DIR", "ship_policy"]
