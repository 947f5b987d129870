"""Dataset shards: one zip file per shard, byte-for-byte reproducible.

Layout of ``shard_0003.zip``::

    manifest.json                       generator version, seed, split, subjects, samples
    subjects/{s}/mesh_vertices.npy      (V, 3) float32 clothed mesh, body frame, metres
    subjects/{s}/mesh_faces.npy         (F, 3) int32
    subjects/{s}/mesh_colors.npy        (V, 3) uint8 albedo
    subjects/{s}/occ_points.npy         (N, 3) float32 occupancy samples, body frame
    subjects/{s}/occ_inside.npy         (N,) bool
    samples/{i}/rgb.png                 (H, W, 3) RGB render over a random backdrop
    samples/{i}/mask.png                (H, W) 0/255 person mask
    samples/{i}/normal_front.png        clothed normal maps, encoded as in icon.render.camera
    samples/{i}/normal_back.png
    samples/{i}/body_normal_front.png   body normal maps, same conventions
    samples/{i}/body_normal_back.png

Per-sample metadata (camera, body parameters, subject index, view yaw, light) is in the
manifest. Entries have fixed timestamps and a fixed order, images are PNG (deterministic
encoder), arrays are ``.npy``: the same inputs give identical bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from icon.io import atomic_path, write_json

#: zip entry timestamp (the earliest zip allows): makes shards reproducible
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)
MANIFEST = "manifest.json"
IMAGE_KEYS = ("rgb", "mask", "normal_front", "normal_back", "body_normal_front",
              "body_normal_back")
SUBJECT_KEYS = ("mesh_vertices", "mesh_faces", "mesh_colors", "occ_points", "occ_inside")


def _png(image: np.ndarray) -> bytes:
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise OSError(f"could not encode an image of shape {image.shape}")
    return buf.tobytes()


def _unpng(data: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError("corrupt PNG entry")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image.ndim == 3 else image


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


class ShardWriter:
    """Collects subjects and samples, then writes the shard atomically with :meth:`close`."""

    def __init__(self, path: str | os.PathLike, manifest: dict[str, Any]):
        self.path = Path(path)
        self.manifest = dict(manifest, subjects=[], samples=[])
        self._entries: list[tuple[str, bytes, int]] = []

    def add_subject(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> int:
        s = len(self.manifest["subjects"])
        for key in SUBJECT_KEYS:
            self._entries.append((f"subjects/{s}/{key}.npy", _npy(arrays[key]),
                                  zipfile.ZIP_DEFLATED))
        self.manifest["subjects"].append(meta)
        return s

    def add_sample(self, images: dict[str, np.ndarray], meta: dict[str, Any]) -> int:
        i = len(self.manifest["samples"])
        for key in IMAGE_KEYS:
            self._entries.append((f"samples/{i}/{key}.png", _png(images[key]),
                                  zipfile.ZIP_STORED))
        self.manifest["samples"].append(meta)
        return i

    def close(self) -> Path:
        with atomic_path(self.path) as tmp, zipfile.ZipFile(tmp, "w") as zf:
            entries = [(MANIFEST, json.dumps(self.manifest, indent=1, sort_keys=True).encode(),
                        zipfile.ZIP_DEFLATED)] + self._entries
            for name, data, method in entries:
                info = zipfile.ZipInfo(name, date_time=_FIXED_DATE)
                info.compress_type = method
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)
        return self.path


class Shard:
    """Read access to a shard written by :class:`ShardWriter`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        try:
            self._zip = zipfile.ZipFile(self.path)
            self.manifest = json.loads(self._zip.read(MANIFEST))
        except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError) as exc:
            raise ValueError(f"{self.path}: not a readable dataset shard ({exc}); "
                             "delete it and rerun the synth target") from exc

    def __len__(self) -> int:
        return len(self.manifest["samples"])

    def sample(self, i: int) -> dict[str, Any]:
        """Images of sample ``i`` (uint8 arrays; mask as bool) plus its metadata."""
        out: dict[str, Any] = {key: _unpng(self._zip.read(f"samples/{i}/{key}.png"))
                               for key in IMAGE_KEYS}
        out["mask"] = out["mask"] > 127
        out["meta"] = self.manifest["samples"][i]
        return out

    def subject(self, s: int) -> dict[str, np.ndarray]:
        """Mesh and occupancy samples of subject ``s``."""
        return {key: np.load(io.BytesIO(self._zip.read(f"subjects/{s}/{key}.npy")))
                for key in SUBJECT_KEYS}

    def close(self) -> None:
        self._zip.close()


def write_split_manifest(shard_paths, out_path: str | os.PathLike) -> dict[str, Any]:
    """One JSON per split: its shards (in order), their sample and subject counts, SHA-256,
    and the seed, settings and generator version they share."""
    shards = []
    common: dict[str, Any] | None = None
    for path in sorted(Path(p) for p in shard_paths):
        shard = Shard(path)
        m = shard.manifest
        keys = {k: m[k] for k in ("generator_version", "split", "seed", "settings")}
        if common is None:
            common = keys
        elif keys != common:
            raise ValueError(f"{path}: made with other settings than the split's first shard "
                             f"({keys} vs {common}); rebuild the split")
        families: dict[str, int] = {}
        for subject in m["subjects"]:
            families[subject["pose_family"]] = families.get(subject["pose_family"], 0) + 1
        shards.append({"file": path.name, "shard": m["shard"], "samples": len(m["samples"]),
                       "subjects": len(m["subjects"]), "pose_families": families,
                       "sha256": hashlib.sha256(path.read_bytes()).hexdigest()})
        shard.close()
    manifest = dict(common or {}, shards=shards,
                    samples=sum(s["samples"] for s in shards),
                    subjects=sum(s["subjects"] for s in shards))
    write_json(out_path, manifest)
    return manifest
