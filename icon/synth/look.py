"""Renders closer to photographs: materials, several lights, occlusion, clutter.

The plain look of the first generator (one directional light, Lambert, a flat or smooth
backdrop) lets a network learn one shading rule. Photographs have more: a key light and
softer fill and rim lights of other colours, light from the sky above and bounced from the
floor below (a hemisphere ambient), ambient occlusion in creases and between the limbs,
specular highlights whose sharpness depends on the fabric (a satin or leather sheen, a
matte knit), fabric texture at the scale of the weave, and backgrounds that are dark, busy
or close to the clothes' colour. :func:`photo_shade` renders one view from the ray-cast
maps of the clothed mesh; everything it draws comes from ``rng``.

Materials are per layer of the outfit (:func:`layer_materials`): a ``Material`` per garment,
hair and skin, looked up per pixel through the mesh vertex's layer.

Camera effects (noise, blur, JPEG, colour shifts) are not here: the normal networks' own
augmentation draws them per batch (:mod:`icon.normals.data`).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from icon.render.camera import OrthoCamera, pixel_centers_ndc
from icon.render.raycast import RayCaster, RenderMaps

#: fabric textures: none, a diagonal twill (denim, suiting), vertical ribs (knit), a
#: fine random weave
TEXTURES = ("none", "twill", "ribs", "weave")


@dataclasses.dataclass(frozen=True)
class Material:
    """How a layer reflects light.

    Attributes:
        specular: strength of the highlight (0: matte).
        shininess: Blinn-Phong exponent (higher: a smaller, sharper highlight).
        texture: one of :data:`TEXTURES`.
        period_m: the texture's period, metres.
        contrast: the texture's albedo modulation (fraction).
    """

    specular: float
    shininess: float
    texture: str = "none"
    period_m: float = 0.003
    contrast: float = 0.0


#: skin and hair
SKIN = Material(specular=0.12, shininess=18.0, texture="weave", period_m=0.002, contrast=0.04)
HAIR = Material(specular=0.25, shininess=30.0, texture="ribs", period_m=0.0015, contrast=0.25)


def garment_material(kind: str, rng: np.random.Generator) -> Material:
    """A plausible fabric for a garment type."""
    u = rng.uniform
    if kind == "shoes":
        return Material(float(u(0.2, 0.6)), float(u(20, 80)))
    if kind in ("coat", "jacket") and rng.random() < 0.25:  # leather
        return Material(float(u(0.35, 0.7)), float(u(25, 70)), "weave", 0.002, 0.05)
    if kind in ("dress", "skirt", "shirt", "tie", "scarf") and rng.random() < 0.25:  # satin
        return Material(float(u(0.3, 0.6)), float(u(15, 40)), "twill", float(u(0.001, 0.002)),
                        0.05)
    texture = str(rng.choice(["twill", "ribs", "weave", "none"], p=[0.35, 0.25, 0.3, 0.1]))
    return Material(float(u(0.02, 0.15)), float(u(4, 15)), texture,
                    float(u(0.002, 0.006)), float(u(0.05, 0.2)))


def layer_materials(layer_kinds: list[str], rng: np.random.Generator) -> list[Material]:
    """One material per layer name (garment kinds, ``hair_*``), in order."""
    return [HAIR if k.startswith("hair") else garment_material(k, rng) for k in layer_kinds]


def fabric_texture(points: np.ndarray, material: Material, seed: int) -> np.ndarray:
    """(N,) albedo factor around 1 at (N, 3) surface points (metres)."""
    if material.texture == "none" or material.contrast <= 0:
        return np.ones(len(points), dtype=np.float32)
    k = 2.0 * math.pi / material.period_m
    if material.texture == "twill":
        s = np.sin(k * (points[:, 0] + points[:, 2]) / math.sqrt(2.0))
    elif material.texture == "ribs":
        s = np.sin(k * points[:, 0]) * 0.7 + np.sin(k * points[:, 1]) * 0.3
    else:
        rng = np.random.default_rng(seed)
        waves = rng.normal(size=(6, 3))
        waves *= k / np.linalg.norm(waves, axis=1, keepdims=True)
        s = np.sin(points @ waves.T + rng.uniform(0, 2 * math.pi, 6)).sum(axis=1) / 2.5
    return (1.0 + material.contrast * s).astype(np.float32)


def ambient_occlusion(depth: np.ndarray, mask: np.ndarray, radius_px: int = 9,
                      strength: float = 6.0) -> np.ndarray:
    """(H, W) float32 screen-space occlusion in [0, 1] (1: open).

    A pixel whose depth (NDC, towards the viewer +) lies below the mean depth of its
    neighbourhood sits in a crease or behind a limb and receives less ambient light.
    """
    d = np.where(mask, depth, np.nan).astype(np.float32)
    filled = np.where(mask, d, np.nanmin(d) if mask.any() else 0.0).astype(np.float32)
    size = 2 * radius_px + 1
    mean = cv2.blur(filled, (size, size))
    occlusion = np.clip((mean - filled) * strength, 0.0, 0.7)
    return np.where(mask, 1.0 - occlusion, 1.0).astype(np.float32)


def busy_backdrop(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) float32 clutter: overlapping rectangles, lines and a floor edge."""
    img = np.empty((size, size, 3), dtype=np.float32)
    img[:] = rng.uniform(0.05, 0.8, 3)
    for _ in range(int(rng.integers(6, 20))):
        x0, y0 = rng.integers(0, size, 2)
        w, h = rng.integers(size // 16, size // 2, 2)
        cv2.rectangle(img, (int(x0), int(y0)), (int(x0 + w), int(y0 + h)),
                      tuple(float(c) for c in rng.uniform(0.0, 1.0, 3)), -1)
    for _ in range(int(rng.integers(2, 8))):
        p, q = rng.integers(0, size, (2, 2))
        cv2.line(img, tuple(int(c) for c in p), tuple(int(c) for c in q),
                 tuple(float(c) for c in rng.uniform(0.0, 1.0, 3)), int(rng.integers(1, 6)))
    floor = int(rng.uniform(0.6, 0.95) * size)
    img[floor:] = img[floor:] * 0.5 + rng.uniform(0.1, 0.6, 3) * 0.5
    return cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.5, 3.0)))


def photo_backdrop(rng: np.random.Generator, size: int, person_rgb: np.ndarray,
                   plain_backdrop) -> np.ndarray:
    """A backdrop: busy clutter, dark, close to the person's own colour, or plain."""
    r = rng.random()
    if r < 0.35:
        return busy_backdrop(rng, size)
    if r < 0.55:  # dark, or near the clothes' colour: the silhouette is hard to see
        base = person_rgb * rng.uniform(0.6, 1.2) if rng.random() < 0.5 else \
            rng.uniform(0.0, 0.12, 3)
        noise = rng.normal(scale=0.02, size=(size, size, 1))
        return np.clip(base + noise, 0, 1).astype(np.float32)
    return plain_backdrop(rng, size)


def photo_shade(caster: RayCaster, front: RenderMaps, camera: OrthoCamera, albedo: np.ndarray,
                layers: np.ndarray, materials: list[Material], seed: int,
                rng: np.random.Generator, shadows: bool = True) -> np.ndarray:
    """(H, W, 3) float32 linear-ish RGB in [0, 1] of the person (background 0).

    Args:
        caster: the ray caster of the clothed mesh (for shadow rays).
        front: its front maps for ``camera``.
        albedo: (H, W, 3) float32 in [0, 1].
        layers: (Vc,) int, each mesh vertex's layer (index into ``materials``; -1: skin).
        materials: one :class:`Material` per layer.
        seed: texture seed.
        shadows: cast shadow rays for the key light.
    """
    mask = front.mask
    n = front.normal
    # per pixel, the layer of the triangle corner with the largest barycentric weight
    tri = caster.faces[front.face_id[mask]]
    corner = front.bary[mask].argmax(axis=1)
    layer = np.asarray(layers)[tri[np.arange(len(tri)), corner]]
    table = [SKIN] + list(materials)
    spec = np.array([m.specular for m in table], dtype=np.float32)[layer + 1]
    shine = np.array([m.shininess for m in table], dtype=np.float32)[layer + 1]
    # surface points (mesh frame, metres) for the weave
    xy = pixel_centers_ndc(front.mask.shape[0])[mask]
    ndc = np.concatenate([xy, front.depth[mask][:, None]], axis=1)
    points = camera.from_ndc(ndc.astype(np.float64))
    tex = np.ones(len(points), dtype=np.float32)
    for i, m in enumerate(table):
        sel = layer + 1 == i
        if sel.any():
            tex[sel] = fabric_texture(points[sel], m, seed + i)
    base = albedo[mask] * tex[:, None]

    nm = n[mask]
    sky = rng.uniform(0.7, 1.0, 3) * np.array([0.9, 0.95, 1.05])
    ground = rng.uniform(0.2, 0.6, 3)
    hemi = 0.5 * (1.0 + nm[:, 1:2])  # camera y up
    ambient = float(rng.uniform(0.15, 0.4)) * (hemi * sky + (1 - hemi) * ground)
    ambient = ambient * ambient_occlusion(front.depth, mask)[mask][:, None]
    colour = base * ambient
    view = np.array([0.0, 0.0, 1.0], dtype=np.float32)
    lights = int(rng.integers(1, 4))
    for k in range(lights):
        if k == 0:  # key light from the front half
            d = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.1, 0.9), rng.uniform(0.3, 1.0)])
            power = rng.uniform(0.7, 1.1)
        else:  # fill or rim
            d = rng.normal(size=3)
            d[2] = abs(d[2]) * (1 if k == 1 else -0.3)
            power = rng.uniform(0.15, 0.5)
        d = (d / np.linalg.norm(d)).astype(np.float32)
        tint = rng.uniform(0.85, 1.15, 3) * power
        lit = np.ones(len(nm), dtype=np.float32)
        if k == 0 and shadows:
            lit = caster.shadow(front, d, camera, samples=4, spread=0.08)[mask]
        ndl = np.clip(nm @ d, 0.0, None) * lit
        half = (d + view) / np.linalg.norm(d + view)
        highlight = spec * np.clip(nm @ half, 0.0, None) ** shine * (ndl > 0) * lit
        colour = colour + tint * (base * ndl[:, None] + highlight[:, None])
    out = np.zeros(mask.shape + (3,), dtype=np.float32)
    out[mask] = colour
    return np.clip(out, 0.0, 1.0)


def mesh_layers(clothed, vertices: np.ndarray) -> np.ndarray:
    """(Vc,) int16 layer of each clothed-mesh vertex (-1: skin)."""
    owner, _ = clothed.layer_at(vertices)
    return owner.astype(np.int16)


__all__ = ["HAIR", "SKIN", "TEXTURES", "Material", "ambient_occlusion", "busy_backdrop",
           "fabric_texture", "garment_material", "layer_materials",
           "mesh_layers", "photo_backdrop", "photo_shade"]
