"""Training data of the normal networks: synthetic shards in memory, crops, augmentation.

Each shard sample gives the person image, its mask, the clothed normal maps (front and
back: the targets) and the ground-truth body's normal maps. At inference the body comes
from a fit, not from ground truth, so :func:`load_samples` also renders, for every sample,
the normal maps of a *perturbed* body (:func:`icon.body.perturb.perturb_params` at a
random fraction of the paper's perturbation scale) with the sample's own camera; training
draws the perturbed maps with probability ``perturb_prob``. With ``fill_prob`` > 0, that
perturbed body is, with this probability, also fattened by a random fraction of the room
inside its clothes (:func:`icon.body.perturb.fill_clothes`): a fit to a photo matches the
*clothed* silhouette, so the body the networks get at inference fills loose clothes, while
the ground-truth body sits inside them. Closer still to inference, ``fitted_paths`` gives
every sample the body the pipeline itself fits to it (:mod:`icon.normals.fitted`), which
:class:`Batches` uses with probability ``fitted_prob`` in place of the perturbed one.
Trained on the true body alone, the networks learn "where the body is, the cloth is the
body plus a thin layer" and copy a fitted body's anatomy.

:class:`Batches` draws random ``crop`` x ``crop`` windows (the networks are fully
convolutional and see the same pixel scale as at 512^2 inference) that contain part of the
person, and augments them towards real photos:

- colour: brightness, contrast, saturation, per-channel gain, gamma;
- blur (Gaussian), sensor noise, JPEG re-compression;
- segmentation errors: the input mask eroded or dilated by a few pixels (the RGB is masked
  by the *input* mask; the loss uses the true mask);
- partial occlusion: a random block pasted over the image (and cut out of the input mask
  half of the time, as a segmenter would);
- out-of-frame crops: everything beyond a random edge of the window is blanked, as when the
  person leaves the frame; the loss ignores the blanked part;
- horizontal flips (image and maps mirrored, normals' x negated);
- albedo patterns (``Augment.pattern``, :func:`paint_pattern`): stripes, checks, prints or
  blocks painted over the person as a change of the cloth's colour, bent by a smooth
  random warp, the targets unchanged. The renders' own patterns are printed on the
  garments, so a pattern's edges there come with the cloth's geometry (its hems, its
  foreshortening); without this the networks read a striped shirt's stripes as
  horizontal folds (a real photo with stripes painted on changes G_front's map by 5 deg
  on average, all of it in ridges along the stripes).

Arrays: images (N, H, W, 3) uint8; masks (N, H, W) bool; normal maps (N, H, W, 3) uint8
encoded as :func:`icon.render.camera.encode_normals`. Batches are float32 torch tensors,
channels first.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import cv2
import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.body.perturb import clothes_gap, fill_clothes, perturb_params
from icon.normals.fitted import read_fitted
from icon.render.camera import OrthoCamera, decode_normals
from icon.render.raycast import RayCaster
from icon.synth.shards import Shard

log = logging.getLogger(__name__)

MAP_KEYS = ("normal_front", "normal_back", "body_normal_front", "body_normal_back",
            "pert_normal_front", "pert_normal_back")
#: the maps of the body the pipeline fits to the sample (:mod:`icon.normals.fitted`)
FIT_KEYS = ("fit_normal_front", "fit_normal_back")
#: the phenotypes ``reshape_prob`` redraws (:func:`load_samples`)
RESHAPED = ("gender", "muscle", "weight")


@dataclasses.dataclass
class Samples:
    """Every sample of some shards, in memory (see the module docstring for the arrays)."""

    rgb: np.ndarray
    mask: np.ndarray
    maps: dict[str, np.ndarray]  # MAP_KEYS (and FIT_KEYS) -> (N, H, W, 3) uint8
    meta: list[dict]
    fitted: np.ndarray | None = None  # (N,) bool: the sample has fitted-body maps

    def __len__(self) -> int:
        return len(self.rgb)


def load_samples(shard_paths, *, perturb_seed: int = 0, max_samples: int | None = None,
                 body=None, fill_prob: float = 0.0, fitted_paths=None,
                 reshape_prob: float = 0.0) -> Samples:
    """Read the shards' samples and render a perturbed body's normal maps for each.

    ``fill_prob``: the probability that a sample's perturbed body is also fattened into its
    clothes by a fraction ~ U(0, 1) of :func:`icon.body.perturb.clothes_gap` (see the module
    docstring). Those draws come from their own random stream, so 0 gives the maps of
    earlier versions unchanged.

    ``reshape_prob``: the probability that the perturbed body's build is redrawn: its
    phenotypes :data:`RESHAPED` (gender, muscle, weight), which set the relief of the chest,
    belly and buttocks more than the skeleton, each uniform in [0, 1] before the perturbation
    (its own random stream too). A fit to a clothed photo cannot tell a man from a woman nor
    a heavy body from a jacket (README, "Body fitting"), and networks trained on bodies of
    the person's own build paint that fitted body's breasts and belly into a suit; with
    another build under the same clothes they have to take the relief from the image.

    ``fitted_paths``: one :mod:`icon.normals.fitted` file per shard (same order): the body
    the pipeline fits to each sample, as ``maps["fit_normal_*"]`` and ``fitted`` (False
    where the fit failed; those samples' fitted maps are the perturbed ones).
    """
    body = body if body is not None else load_body_model("anny")
    faces = body.faces.numpy()
    rng = np.random.default_rng(perturb_seed)
    fill_rng = np.random.default_rng([perturb_seed, 1])
    reshape_rng = np.random.default_rng([perturb_seed, 2])
    reshaped = [body.shape_names.index(name) for name in RESHAPED]
    rgb, mask, meta, fitted = [], [], [], []
    maps: dict[str, list] = {k: [] for k in MAP_KEYS + (FIT_KEYS if fitted_paths else ())}
    shard_paths = list(shard_paths)
    if fitted_paths is not None and len(fitted_paths) != len(shard_paths):
        raise ValueError(f"{len(fitted_paths)} fitted-body files for {len(shard_paths)} shards")
    t0 = time.perf_counter()
    for j, path in enumerate(shard_paths):
        shard = Shard(path)
        gaps: dict[int, np.ndarray] = {}  # subject -> clothes_gap, per shard
        fit = read_fitted(fitted_paths[j], len(shard)) if fitted_paths else None
        for i in range(len(shard)):
            if max_samples is not None and len(rgb) >= max_samples:
                break
            s = shard.sample(i)
            subject = shard.manifest["subjects"][s["meta"]["subject"]]
            params = BodyParams.from_numpy(subject["body_params"], dtype=body.dtype)
            start = params
            if reshape_prob > 0 and reshape_rng.random() < reshape_prob:
                shape = params.shape.clone()
                shape[0, reshaped] = torch.as_tensor(reshape_rng.uniform(size=len(reshaped)),
                                                     dtype=shape.dtype)
                start = dataclasses.replace(params, shape=shape)
            noisy = perturb_params(body, start, rng, scale=float(rng.uniform(0.0, 1.0)))
            with torch.no_grad():
                verts = body(noisy).vertices[0].numpy()
            if fill_prob > 0 and fill_rng.random() < fill_prob:
                who = s["meta"]["subject"]
                if who not in gaps:
                    with torch.no_grad():
                        true_verts = body(params).vertices[0].numpy()
                    cloth = shard.subject(who)
                    gaps[who] = clothes_gap(true_verts, faces, cloth["mesh_vertices"],
                                            cloth["mesh_faces"])
                verts = fill_clothes(verts, faces, gaps[who], float(fill_rng.uniform()))
            camera = OrthoCamera.from_dict(s["meta"]["camera"])
            front, back = RayCaster(verts, faces, size=camera.image_size).render_pair(camera)
            rgb.append(s["rgb"])
            mask.append(s["mask"])
            for key in MAP_KEYS[:4]:
                maps[key].append(s[key])
            maps["pert_normal_front"].append(front.normal_rgb())
            maps["pert_normal_back"].append(back.normal_rgb())
            if fit is not None:
                good = bool(fit["ok"][i])
                fitted.append(good)
                for side in ("front", "back"):
                    maps[f"fit_normal_{side}"].append(fit[f"normal_{side}"][i] if good
                                                      else maps[f"pert_normal_{side}"][-1])
            meta.append(dict(s["meta"], shard=str(path), pose_family=subject["pose_family"]))
        shard.close()
    if not rgb:
        raise ValueError(f"no samples in {[str(p) for p in shard_paths]}; build them with "
                         "`snakemake synth`")
    log.info("loaded %d samples from %d shards in %.1f s", len(rgb), len(list(shard_paths)),
             time.perf_counter() - t0)
    if fitted_paths:
        log.info("%d of %d samples have a fitted body", sum(fitted), len(fitted))
    return Samples(rgb=np.stack(rgb), mask=np.stack(mask),
                   maps={k: np.stack(v) for k, v in maps.items()}, meta=meta,
                   fitted=np.array(fitted, bool) if fitted_paths else None)


def decode_maps(encoded: np.ndarray) -> np.ndarray:
    """(..., H, W, 3) uint8 encoded normal maps -> (..., 3, H, W) float32 unit normals."""
    n, _ = decode_normals(encoded)
    return np.moveaxis(n, -1, -3)


@dataclasses.dataclass
class Augment:
    """Probabilities and ranges of the augmentations (see the module docstring)."""

    colour: float = 0.9
    blur: float = 0.3
    noise: float = 0.3
    jpeg: float = 0.3
    mask_morph: float = 0.5
    mask_morph_px: int = 6
    occlusion: float = 0.2
    out_of_frame: float = 0.15
    flip: float = 0.5
    #: probability of an albedo pattern painted over the person (:func:`paint_pattern`)
    pattern: float = 0.0


@dataclasses.dataclass
class Batch:
    """One training batch; all (B, C, h, w) float32."""

    rgb: torch.Tensor  # (B, 3) in [0, 1], augmented
    mask_in: torch.Tensor  # (B, 1) the input mask (possibly eroded / dilated / occluded)
    mask: torch.Tensor  # (B, 1) where the loss applies: true mask AND input mask
    body_front: torch.Tensor  # (B, 3) unit normals, zeros off the body
    body_back: torch.Tensor
    target_front: torch.Tensor  # (B, 3) clothed normals
    target_back: torch.Tensor
    #: (B, 3) the same crops as ``rgb`` without the painted pattern, every other
    #: augmentation the same, and (B, 1) 1 where a pattern was painted; None unless the
    #: batches were asked for them (``Batches(plain=True)``: the pattern leak loss)
    rgb_plain: torch.Tensor | None = None
    painted: torch.Tensor | None = None

    def to(self, device) -> Batch:
        # field by field: dataclasses.astuple would deep-copy every tensor first
        return Batch(*(None if t is None else t.to(device)
                       for t in (getattr(self, f.name) for f in dataclasses.fields(self))))


class Batches:
    """Random augmented crops of :class:`Samples` (see the module docstring)."""

    def __init__(self, samples: Samples, *, batch_size: int = 8, crop: int = 256,
                 perturb_prob: float = 0.75, augment: Augment | None = None, seed: int = 0,
                 fitted_prob: float = 0.0, plain: bool = False):
        self.samples, self.batch_size, self.crop = samples, batch_size, crop
        self.plain = bool(plain)
        self.perturb_prob, self.fitted_prob = perturb_prob, fitted_prob
        if fitted_prob > 0 and samples.fitted is None:
            raise ValueError("fitted_prob > 0 needs samples loaded with fitted bodies "
                             "(load_samples(fitted_paths=...))")
        self.augment = augment if augment is not None else Augment()
        self.rng = np.random.default_rng(seed)
        size = samples.rgb.shape[1]
        if crop > size:
            raise ValueError(f"crop {crop} is larger than the images ({size})")
        # person pixels per sample, to centre crops on the person
        self._rows = [np.nonzero(m.any(1))[0] for m in samples.mask]

    def _window(self, i: int) -> tuple[int, int]:
        size, c = self.samples.rgb.shape[1], self.crop
        rows = self._rows[i]
        r = int(self.rng.integers(rows[0], rows[-1] + 1))
        cols = np.nonzero(self.samples.mask[i, r])[0]
        col = int(self.rng.choice(cols)) if len(cols) else size // 2
        top = int(np.clip(r - self.rng.integers(c // 4, 3 * c // 4), 0, size - c))
        left = int(np.clip(col - self.rng.integers(c // 4, 3 * c // 4), 0, size - c))
        return top, left

    def __iter__(self):
        return self

    def __next__(self) -> Batch:
        items = [self._item(int(self.rng.integers(len(self.samples))))
                 for _ in range(self.batch_size)]
        return Batch(*(torch.from_numpy(np.stack(x)) for x in zip(*items, strict=True)))

    def _item(self, i: int):
        s, a, rng, c = self.samples, self.augment, self.rng, self.crop
        top, left = self._window(i)
        win = (slice(top, top + c), slice(left, left + c))
        rgb = s.rgb[i][win].astype(np.float32) / 255.0
        mask = s.mask[i][win].copy()
        prefix = "pert_" if rng.random() < self.perturb_prob else "body_"
        if self.fitted_prob > 0 and prefix == "pert_" and s.fitted[i] \
                and rng.random() < self.fitted_prob:
            prefix = "fit_"
        body_f = decode_maps(s.maps[prefix + "normal_front"][i][win])
        body_b = decode_maps(s.maps[prefix + "normal_back"][i][win])
        tgt_f = decode_maps(s.maps["normal_front"][i][win])
        tgt_b = decode_maps(s.maps["normal_back"][i][win])
        plain, painted = rgb, False
        if a.pattern > 0 and rng.random() < a.pattern:  # no draw at 0: older recipes' streams
            rgb, painted = paint_pattern(rgb, mask, rng), True
        keep = self.plain and painted
        rgb, plain = _twice(_photometric, rgb, plain, a, rng, keep=keep)
        mask_in = mask.copy()
        if rng.random() < a.mask_morph:
            mask_in = _morph(mask_in, int(rng.integers(1, a.mask_morph_px + 1)),
                             dilate=bool(rng.random() < 0.5))
        if rng.random() < a.occlusion:
            (rgb, occluded), other = _twice(_occlude, rgb, plain, mask_in, rng, keep=keep)
            plain = other[0] if keep else plain
            mask_in = occluded
        frame = np.ones((c, c), bool)
        if rng.random() < a.out_of_frame:
            frame = _frame_cut(c, rng)
        mask_in &= frame
        loss_mask = mask & mask_in  # no loss where the input hides the person
        fr = frame[None]
        body_f, body_b = body_f * fr, body_b * fr
        rgb = rgb * frame[..., None]
        arrays = [np.moveaxis(rgb, -1, 0), mask_in[None].astype(np.float32),
                  loss_mask[None].astype(np.float32), body_f, body_b, tgt_f, tgt_b]
        if self.plain:
            plain = rgb if not painted else plain * frame[..., None]
            arrays += [np.moveaxis(plain, -1, 0), np.float32(painted)]
        if rng.random() < a.flip:
            arrays = [x if x.ndim == 0 else np.ascontiguousarray(x[..., ::-1]) for x in arrays]
            for x in arrays[3:7]:
                x[0] = -x[0]  # mirrored normals: x component negated
        return [np.ascontiguousarray(x, dtype=np.float32) for x in arrays]


def _twice(augment, rgb: np.ndarray, plain: np.ndarray, *args, keep: bool):
    """``(augment(rgb, *args), augment(plain, *args))`` with the same random draws (the
    generator, ``args[-1]``, is rewound in between: every augmentation here draws the same
    numbers whatever the pixels), so the stream goes on as after one call; without
    ``keep``, ``plain`` is returned as it is and only ``rgb`` is augmented."""
    if not keep:
        return augment(rgb, *args), plain
    rng = args[-1]
    state = rng.bit_generator.state
    out = augment(plain, *args)
    rng.bit_generator.state = state
    return augment(rgb, *args), out


def _photometric(rgb: np.ndarray, a: Augment, rng: np.random.Generator) -> np.ndarray:
    """(h, w, 3) float32 [0, 1] -> augmented copy (colour, blur, noise, JPEG)."""
    if rng.random() < a.colour:
        grey = rgb.mean(-1, keepdims=True)
        rgb = grey + (rgb - grey) * rng.uniform(0.5, 1.4)  # saturation
        rgb = (rgb - 0.5) * rng.uniform(0.7, 1.3) + 0.5  # contrast
        rgb = rgb * rng.uniform(0.7, 1.3) * rng.uniform(0.9, 1.1, size=3)  # brightness, gain
        rgb = np.clip(rgb, 0.0, 1.0) ** rng.uniform(0.8, 1.25)  # gamma
    if rng.random() < a.blur:
        rgb = cv2.GaussianBlur(rgb, (0, 0), float(rng.uniform(0.5, 2.0)))
    if rng.random() < a.noise:
        rgb = rgb + rng.normal(0.0, rng.uniform(0.005, 0.04), size=rgb.shape)
    rgb = np.clip(rgb, 0.0, 1.0).astype(np.float32)
    if rng.random() < a.jpeg:
        u8 = np.rint(rgb * 255).astype(np.uint8)
        ok, buf = cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 91))])
        rgb = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED).astype(np.float32) / 255.0
    return rgb


#: the kinds of :func:`paint_pattern`
PATTERN_KINDS = ("stripes", "checks", "prints", "blocks")


def paint_pattern(rgb: np.ndarray, mask: np.ndarray, rng: np.random.Generator,
                  kind: str | None = None) -> np.ndarray:
    """An albedo pattern painted over part of the person: the colour of the cloth changes,
    its shading (the geometry) does not.

    The pattern is a binary field ``t`` (``kind``, drawn when None: stripes at any angle;
    checks; prints, blobs of smooth noise; blocks, a few rectangles as logos or patches),
    of period 4-48 pixels (about 1.5-18 cm on a person framed at 512^2), bent by a smooth
    random displacement of up to half a period and softened by up to 1.5 pixels. Where
    ``t`` is on, the colour is scaled by random factors in [0.15, 2.5] (multiplying keeps
    the shading: pixel = albedo x shading): in half the patterns one per channel (another
    hue), in the other half one for all three, in [0.15, 0.8] or [1.25, 2.5] (a darker or
    lighter shade of the same colour, as black-and-white stripes: the prints a network
    most easily reads as shading). It covers the whole mask or the part on one side of a
    random line (one garment of two).

    Args:
        rgb: (h, w, 3) float32 in [0, 1]; mask: (h, w) bool, the person.

    Returns:
        (h, w, 3) float32 in [0, 1], a new array (unchanged outside the painted part).
    """
    h, w = mask.shape
    kind = kind or str(rng.choice(PATTERN_KINDS))
    period = float(rng.uniform(4.0, 48.0))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    warp = period * float(rng.uniform(0.0, 0.5))
    cells = int(rng.integers(2, 6))
    for grid in (yy, xx):
        field = rng.uniform(-1.0, 1.0, size=(cells, cells)).astype(np.float32)
        grid += warp * cv2.resize(field, (w, h), interpolation=cv2.INTER_CUBIC)
    angle = float(rng.uniform(0.0, np.pi))
    along = np.cos(angle) * yy + np.sin(angle) * xx
    across = -np.sin(angle) * yy + np.cos(angle) * xx
    if kind == "stripes":
        t = (np.sin(2 * np.pi * along / period) > rng.uniform(-0.6, 0.6))
    elif kind == "checks":
        t = (np.sin(2 * np.pi * along / period) > 0) ^ (np.sin(2 * np.pi * across / period) > 0)
    elif kind == "prints":
        small = rng.normal(size=(max(2, int(h / period)), max(2, int(w / period))))
        noise = cv2.resize(small.astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        t = noise > rng.uniform(0.3, 1.0)
    elif kind == "blocks":
        t = np.zeros((h, w), bool)
        for _ in range(int(rng.integers(1, 5))):
            bh, bw = (rng.uniform(0.5, 3.0, size=2) * period).astype(int) + 2
            top, left = int(rng.integers(-bh // 2, h)), int(rng.integers(-bw // 2, w))
            t[max(top, 0):top + bh, max(left, 0):left + bw] = True
    else:
        raise ValueError(f"unknown pattern kind {kind!r}; known: {PATTERN_KINDS}")
    region = mask.copy()
    if rng.random() < 0.5:  # one garment of two: the part on one side of a random line
        a = float(rng.uniform(0.0, 2 * np.pi))
        rows, cols = np.nonzero(mask)
        if len(rows):
            cy, cx = float(rng.choice(rows)), float(rng.choice(cols))
            region &= (np.cos(a) * (yy - cy) + np.sin(a) * (xx - cx)) > 0
    weight = t.astype(np.float32) * region
    soft = float(rng.uniform(0.0, 1.5))
    if soft > 0.3:
        weight = cv2.GaussianBlur(weight, (0, 0), soft) * region
    factor = rng.uniform(0.15, 2.5, size=3).astype(np.float32)
    if rng.random() < 0.5:  # achromatic: a clearly darker or lighter shade of the colour
        factor[:] = rng.uniform(0.15, 0.8) if rng.random() < 0.6 else rng.uniform(1.25, 2.5)
    out = rgb * (1.0 + weight[..., None] * (factor - 1.0))
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _morph(mask: np.ndarray, radius: int, dilate: bool) -> np.ndarray:
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    op = cv2.dilate if dilate else cv2.erode
    return op(mask.astype(np.uint8), kernel).astype(bool)


def _occlude(rgb: np.ndarray, mask: np.ndarray, rng: np.random.Generator):
    c = rgb.shape[0]
    h, w = (rng.uniform(0.1, 0.3, size=2) * c).astype(int) + 1
    top, left = int(rng.integers(0, c - h)), int(rng.integers(0, c - w))
    rgb, mask = rgb.copy(), mask.copy()
    block = rng.uniform(0, 1, size=3) + rng.normal(0, 0.1, size=(h, w, 3))
    rgb[top:top + h, left:left + w] = np.clip(block, 0, 1)
    if rng.random() < 0.5:
        mask[top:top + h, left:left + w] = False
    return rgb, mask


def _frame_cut(c: int, rng: np.random.Generator) -> np.ndarray:
    """(c, c) bool: True inside the frame; one random side cut at 10-40% of the window."""
    frame = np.ones((c, c), bool)
    k = int(rng.uniform(0.1, 0.4) * c)
    side = int(rng.integers(4))
    if side == 0:
        frame[:k] = False
    elif side == 1:
        frame[-k:] = False
    elif side == 2:
        frame[:, :k] = False
    else:
        frame[:, -k:] = False
    return frame
