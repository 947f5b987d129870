"""What every training loop of the project shares: atomic checkpoints, resumption (random
states, data fingerprints). The device and mixed precision are :mod:`icon.device`'s (the
networks' prediction uses them too), the loss-curve pictures :func:`icon.plots.curve_png`.

Resumption, the same for every training of the workflow (``train_implicit``,
``train_normals``, ``avatar``): the resumable state is ``checkpoint.pt`` in the
training's *train folder* (the rule's ``params.train_dir``, ``<stage>_train/`` beside the
stage's outputs), which is never a declared output, so Snakemake does not delete it before
it reruns a killed job. It is written atomically (:func:`save_checkpoint`) every
``checkpoint_every`` steps, with the model, the optimiser, the step, the random states
(:func:`rng_state`) and the position of the data stream, so that a resumed run ends with
the same weights, bit for bit at a fixed thread count, as an uninterrupted one. It is
read on start when its settings (:func:`check_resumable`) and its data
(:func:`fingerprint_arrays`) match the run's; in the workflow a mismatch starts afresh.
It is kept once the final outputs are written: a job killed after its training but
before its outputs were complete resumes at the end, and a longer run (more ``steps``)
continues it.
"""

from __future__ import annotations

import hashlib
import logging
import random
from pathlib import Path

import numpy as np
import torch

from icon.io import atomic_path

log = logging.getLogger(__name__)

#: the name of the resumable state in a train folder
CHECKPOINT_NAME = "checkpoint.pt"


def save_checkpoint(path: str | Path, payload: dict) -> None:
    """``torch.save`` written atomically (a crash leaves the previous checkpoint).

    Saved through a file object: given a path, torch names the zip's inner folder after
    the file (here the temporary file's random name); given a file object, ``archive``.
    So the same payload gives the same bytes.
    """
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        torch.save(payload, f)


def adam_exponential(model, lr: float, lr_final: float, steps: int):
    """Adam at ``lr`` with an exponential decay reaching ``lr_final`` after ``steps`` steps:
    (optimizer, scheduler)."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    gamma = (lr_final / lr) ** (1.0 / max(steps, 1))
    return opt, torch.optim.lr_scheduler.ExponentialLR(opt, gamma)


def rng_state() -> dict:
    """The global random states (torch CPU and CUDA, numpy, Python) of this process, to
    store in a checkpoint and give back to :func:`set_rng_state`."""
    return {"torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict | None) -> None:
    """Restore what :func:`rng_state` saved (None, or a missing part: left as it is)."""
    if not state:
        return
    if state.get("torch") is not None:
        torch.set_rng_state(state["torch"].cpu())
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    if state.get("numpy") is not None:
        np.random.set_state(state["numpy"])
    if state.get("python") is not None:
        random.setstate(state["python"])


def generator_from_state(state: dict) -> np.random.Generator:
    """A numpy Generator continuing from ``Generator.bit_generator.state`` ``state``."""
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    return rng


def fingerprint_arrays(*arrays) -> str:
    """A short hash of the arrays' dtypes, shapes and bytes (the data a training saw), to
    tell a checkpoint of other data from one of this run's."""
    h = hashlib.blake2b(digest_size=8)
    for a in arrays:
        a = a.detach().cpu().numpy() if isinstance(a, torch.Tensor) else np.asarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).data)
    return h.hexdigest()


def state_dict_digest(state: dict) -> str:
    """A hash of a ``state_dict``'s names, dtypes, shapes and values: two trainings that
    end with this same digest have bit-identical weights."""
    h = hashlib.sha256()
    for name, t in state.items():
        t = t.detach().cpu().contiguous() if isinstance(t, torch.Tensor) else torch.as_tensor(t)
        h.update(f"{name}{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def load_resumable(path: str | Path, settings: dict, device: str = "cpu", *,
                   fingerprint: str | None = None, restart_on_mismatch: bool = False
                   ) -> dict | None:
    """The checkpoint at ``path`` if it exists and may resume this run, else None.

    It may when its settings differ from ``settings`` in nothing but
    :data:`RESUMABLE_CHANGES` and, where both have one, its data fingerprint is
    ``fingerprint``. Otherwise: with ``restart_on_mismatch`` (the workflow's choice, whose
    stale state is that of an older input or config) it is ignored (logged) and the run
    starts afresh; without, a ValueError names the file.
    """
    path = Path(path)
    if not path.exists():
        return None
    ckpt = torch.load(path, map_location=device, weights_only=False)
    try:
        check_resumable(path, ckpt.get("settings", {}), settings)
        saved = ckpt.get("fingerprint")
        if fingerprint is not None and saved is not None and saved != fingerprint:
            raise ValueError(f"{path}: written for other data (fingerprint {saved}, this run's "
                             f"{fingerprint}); delete it to start afresh")
    except ValueError as exc:
        if not restart_on_mismatch:
            raise
        log.info("%s; training afresh", exc)
        return None
    return ckpt


#: settings a run may change when it resumes
RESUMABLE_CHANGES = ("steps", "val_every", "checkpoint_every")


def resume_key(settings: dict) -> dict:
    """The settings that must not change when a run resumes (all but
    :data:`RESUMABLE_CHANGES`)."""
    return {k: v for k, v in settings.items() if k not in RESUMABLE_CHANGES}


def check_resumable(path: str | Path, saved: dict, settings: dict) -> None:
    """Refuse (ValueError naming ``path``) to resume a checkpoint whose ``saved`` settings
    differ from the run's ``settings`` in anything but :data:`RESUMABLE_CHANGES`."""
    if resume_key(saved) != resume_key(settings):
        raise ValueError(f"{path}: written with other settings ({saved}) than this run's "
                         f"({settings}); delete it to start afresh")


def resume_checkpoint(path: str | Path, model, opt, sched, device: str,
                      settings: dict | None = None) -> tuple[int, list[dict]] | None:
    """Load a checkpoint with ``model``, ``optimizer``, ``scheduler``, ``step`` and
    ``history`` keys into the given objects if ``path`` exists: (step, history), or None.

    With ``settings`` (the run's), a checkpoint written with other settings (any but
    :data:`RESUMABLE_CHANGES`) is refused with a ValueError that names the file, rather
    than resumed into a mixture of two trainings.
    """
    path = Path(path)
    if not path.exists():
        return None
    ckpt = torch.load(path, map_location=device, weights_only=False)
    if settings is not None:
        check_resumable(path, ckpt.get("settings", {}), settings)
    model.load_state_dict(ckpt["model"])
    opt.load_state_dict(ckpt["optimizer"])
    sched.load_state_dict(ckpt["scheduler"])
    return ckpt["step"], ckpt["history"]
