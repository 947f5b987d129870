"""Procedural clothing and hair as implicit layers around a posed anny body.

The clothed person is the zero level set of one field (metres, negative inside)::

    f(p) = min( d_body(p) - T(p),  f_volume(p) )

- ``d_body`` is the signed distance to the posed body mesh.
- ``T(p) = max(0, max_l c_l(u) * (t_l(u) + w_l(u)))`` is the thickness of the outermost
  layer at the closest body point, where ``u`` is that point's position in the REST pose
  (barycentric interpolation of the rest vertices). Coverage ``c_l``, base thickness ``t_l``
  and wrinkle displacement ``w_l`` are functions of ``u``, so garments, their hems, their
  patterns and their wrinkles are anchored to the body surface and move with it.
- ``f_volume`` adds the garments that bridge the legs (skirts, dresses, coats): a volume
  whose horizontal cross-section at each height is a stadium around the segment joining the
  two legs at that height, flaring towards the hem, and following the posed legs.

Layers: tops (tank, tee, long sleeve, shirt), bottoms (tight/loose trousers, shorts,
skirt), dresses, outerwear (coat, jacket), shoes, hair. Coverage is defined on the rest
mesh from body-part labels and body coordinates (torso height, position along the arm and
leg), then smoothed over the mesh so that the surface is continuous; each layer outside
another is made a little thicker so the outer one wins where they overlap.

Coordinates: body frame (metres, Z up, facing -Y, left +X); see :mod:`icon.body.model`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from icon.geometry.mesh import smooth_vertex_values, vertex_adjacency, vertex_normals_np
from icon.geometry.query import MeshQuery
from icon.synth.drape import (
    compression_folds,
    drape_thickness,
    fold_profile,
    hull_gap,
    principal_compression,
)

TOPS = ("tank", "tee", "long_sleeve", "shirt")
BOTTOMS = ("trousers_tight", "trousers_loose", "shorts", "skirt")
OUTERWEAR = ("coat", "jacket")
GARMENT_TYPES: tuple[str, ...] = TOPS + BOTTOMS + ("dress",) + OUTERWEAR + ("shoes",)
#: pieces only :func:`drape_outfit` adds
ACCESSORIES: tuple[str, ...] = ("tie", "scarf", "hood")
PATTERNS = ("solid", "stripes", "checks", "prints", "noise")
HAIR_STYLES = ("short_cap", "medium", "long")

#: extra thickness per layer rank, so an outer layer covers an inner one (metres)
LAYER_STEP_M = 0.003
#: wrinkles never thin a garment below this (metres): fabric has no holes
MIN_FABRIC_M = 0.0015
#: mesh-smoothing iterations for coverage (about 2-3 cm of taper on anny's mesh)
COVERAGE_SMOOTHING = 6
#: sharpening of smoothed coverage into a hem: values below LO are bare, above HI covered
COVER_LO, COVER_HI = 0.3, 0.7
#: wrinkle sinusoids per layer and their wavelength range (metres); each wave's amplitude
#: is proportional to its wavelength, so ``wrinkle_m`` is reached by the longest waves
#: and the surface slope stays below about 2 * pi * wrinkle_m / 0.15 m
WRINKLE_WAVES = 8
WRINKLE_WAVELENGTH_M = (0.05, 0.15)
#: radius of the skirt volume around the segment joining the hip joints (metres)
SKIRT_HIP_RADIUS_M = 0.095
#: smooth-union radius between the offset layers and the volume (metres)
SMOOTH_UNION_M = 0.012
#: hairline: drop below the top of the head (metres) at azimuths around it (degrees,
#: 0 = the face): forehead, temples, above the ears, behind the ears, nape
HAIRLINE_AZIMUTH_DEG = (0.0, 45.0, 90.0, 125.0, 180.0)
HAIRLINE_DROP_M = (0.075, 0.085, 0.105, 0.15, 0.17)
#: long hair covers the back within this distance of the spine (metres)
LONG_HAIR_HALF_WIDTH_M = 0.15
#: samples along each leg chain for the skirt volume
LEG_SAMPLES = 24
#: structures: extra thickness of a lapel, a pocket, a belt, a cuff; a collar's stand-off
#: from the neck (metres)
LAPEL_M, POCKET_M, BELT_M, CUFF_M, COLLAR_STANDOFF_M = 0.004, 0.003, 0.005, 0.003, 0.008
#: fabric never stands further than this from the body it bridges or hangs from (metres)
MAX_GAP_M = 0.08
#: the hull gap tapers to 0 over this torso height below the neck
NECKLINE_TAPER = 0.15
#: mesh-smoothing iterations of structures (sharper than a hem: about 1-1.5 cm of taper)
STRUCTURE_SMOOTHING = 2
#: hanging flutes of a skirt-like volume: amplitude per metre below the hip (metres / m)
#: and count around the body
FLUTE_GAIN, FLUTE_COUNT = 0.06, (7, 13)

_PALETTE = np.array([
    (0.10, 0.12, 0.16), (0.85, 0.85, 0.82), (0.55, 0.08, 0.10), (0.12, 0.25, 0.50),
    (0.20, 0.38, 0.62), (0.25, 0.40, 0.22), (0.55, 0.45, 0.30), (0.70, 0.62, 0.48),
    (0.40, 0.40, 0.42), (0.75, 0.55, 0.15), (0.45, 0.18, 0.40), (0.90, 0.75, 0.70),
    (0.15, 0.15, 0.15), (0.30, 0.22, 0.16), (0.60, 0.70, 0.80), (0.80, 0.30, 0.25),
])  # fmt: skip


@dataclasses.dataclass
class Pattern:
    """Colour of a garment as a function of the rest-pose position ``u`` (metres)."""

    kind: str
    color: np.ndarray  # (3,) RGB in [0, 1]
    color2: np.ndarray  # (3,) second colour (stripes, checks, prints)
    period_m: float
    direction: np.ndarray  # (3,) unit, stripe direction
    seed: int

    def evaluate(self, u: np.ndarray) -> np.ndarray:
        """(N, 3) colours at rest positions ``u`` (N, 3)."""
        n = len(u)
        base = np.broadcast_to(self.color, (n, 3)).astype(np.float32)
        if self.kind == "solid":
            return base.copy()
        phase = 2.0 * math.pi * (u @ self.direction) / self.period_m
        if self.kind == "stripes":
            t = (np.sin(phase) > 0.3)[:, None]
        elif self.kind == "checks":
            other = np.cross(self.direction, (0.0, 0.0, 1.0))
            other = other / max(np.linalg.norm(other), 1e-6) if np.linalg.norm(other) > 1e-3 \
                else np.array([1.0, 0.0, 0.0])
            phase2 = 2.0 * math.pi * (u @ other) / self.period_m
            t = ((np.sin(phase) > 0) ^ (np.sin(phase2) > 0))[:, None]
        elif self.kind == "prints":
            t = (_smooth_noise(u / self.period_m, self.seed) > 0.55)[:, None]
        elif self.kind == "noise":
            a = _smooth_noise(u / self.period_m, self.seed)[:, None]
            return (base * (0.75 + 0.5 * a)).clip(0, 1).astype(np.float32)
        else:
            raise ValueError(f"unknown pattern {self.kind!r}; known: {PATTERNS}")
        return np.where(t, self.color2, base).astype(np.float32)


def _smooth_noise(x: np.ndarray, seed: int, waves: int = 12) -> np.ndarray:
    """(N,) smooth pseudo-random values in [0, 1] at (N, 3) points (sum of sinusoids)."""
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(waves, 3))
    k *= (2.0 * math.pi / np.linalg.norm(k, axis=1, keepdims=True)) * \
        rng.uniform(0.5, 1.5, (waves, 1))
    phase = rng.uniform(0, 2 * math.pi, waves)
    s = np.sin(x @ k.T + phase).sum(axis=1) / math.sqrt(waves / 2.0)
    return (0.5 + 0.25 * s).clip(0.0, 1.0)


@dataclasses.dataclass
class Garment:
    """One piece of clothing (see :data:`GARMENT_TYPES`).

    Attributes:
        kind: garment type.
        thickness_m: base thickness over the body (ease included).
        loose_m: extra thickness growing towards hems and cuffs.
        wrinkle_m: amplitude of the wrinkle displacement.
        sleeve: fraction of the arm covered, shoulder 0 -> wrist 1 (tops).
        hem: tops: torso height of the bottom edge (0 hip joints, 1 neck); bottoms:
            fraction of the leg covered (0 hip, 0.5 knee, 1 ankle).
        rise: bottoms: torso height of the waistband.
        flare_m: skirt/dress/coat volume: extra radius at the hem.
        pattern: colours.
        rank: layering order (outer is larger).
        seed: wrinkle seed.

    Cloth behaviour and structure (:func:`drape_outfit`; all off by default, which is the
    offset layer of the first generator):
        tension: the fraction of the depth of the body's concavities the fabric bridges
            (1: it follows the convex hull of every cross-section; :func:`hull_gap`).
        hang_slope: fabric falls from a wide part no more steeply than this (rise over
            run, 0: plumb; negative: it does not hang).
        stretch_slope: the same upwards: fabric stretched from below bridges a crease
            across the body (negative: it does not).
        span_m: how far the fabric bridges the body's concavities (:mod:`icon.synth.drape`).
        sag_m: how much it hangs under gravity.
        fold_wavelength_m: wavelength of its compression folds (0: none).
        open_m: half-width at the neck of an open front (jackets, coats, shirts; 0: closed).
        button_h: torso height where an open front closes (below -0.5: open to the hem).
        lapel_m: width of the fold-over band along an open front.
        collar_m: height of a collar standing around the neck.
        pockets: patch pockets (0, 1: chest or back, 2: a pair at the hips).
        belt_m: width of a belt at the waistband (bottoms).
        cuff_m: width of a thicker band at the end of a sleeve or trouser leg.
    """

    kind: str
    thickness_m: float
    loose_m: float
    wrinkle_m: float
    sleeve: float
    hem: float
    rise: float
    flare_m: float
    pattern: Pattern
    rank: int
    seed: int
    tension: float = 0.0
    hang_slope: float = -1.0
    stretch_slope: float = -1.0
    span_m: float = 0.0
    sag_m: float = 0.0
    fold_wavelength_m: float = 0.0
    open_m: float = 0.0
    button_h: float = 0.0
    lapel_m: float = 0.0
    collar_m: float = 0.0
    pockets: int = 0
    belt_m: float = 0.0
    cuff_m: float = 0.0

    @property
    def has_volume(self) -> bool:
        return self.kind in ("skirt", "dress", "coat")

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["pattern"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in dataclasses.asdict(self.pattern).items()}
        return d


@dataclasses.dataclass
class Hair:
    """Hair as a layer over the scalp (and the back for long styles)."""

    style: str
    length_m: float
    thickness_m: float
    rgb: np.ndarray
    seed: int = 0


def _random_pattern(rng: np.random.Generator) -> Pattern:
    kind = rng.choice(PATTERNS, p=[0.4, 0.2, 0.12, 0.13, 0.15])
    c1, c2 = _PALETTE[rng.choice(len(_PALETTE), 2, replace=False)]
    jitter = rng.normal(scale=0.04, size=(2, 3))
    direction = rng.normal(size=3) * (0.3, 0.3, 1.0) if rng.random() < 0.5 \
        else np.array([1.0, 0.0, 0.0]) + rng.normal(scale=0.1, size=3)
    return Pattern(kind=str(kind), color=(c1 + jitter[0]).clip(0, 1),
                   color2=(c2 + jitter[1]).clip(0, 1),
                   period_m=float(rng.uniform(0.02, 0.08)),
                   direction=direction / np.linalg.norm(direction),
                   seed=int(rng.integers(2**31)))


def sample_outfit(rng: np.random.Generator) -> list[Garment]:
    """A plausible outfit: a top and a bottom or a dress, sometimes outerwear, usually shoes."""
    garments: list[Garment] = []

    def add(kind, **kw):
        defaults = {"loose_m": 0.0, "wrinkle_m": 0.001, "sleeve": 0.0, "hem": 0.0,
                    "rise": 0.3, "flare_m": 0.0}
        defaults.update(kw)
        garments.append(Garment(kind=kind, pattern=_random_pattern(rng), rank=len(garments),
                                seed=int(rng.integers(2**31)), **defaults))

    u = rng.uniform
    if rng.random() < 0.18:
        sleeve = float(rng.choice([0.0, 0.3, 0.9]))
        length = u(0.35, 1.0)  # knee-length to floor
        add("dress", thickness_m=u(0.003, 0.007), loose_m=u(0.0, 0.01), wrinkle_m=u(0.001, 0.003),
            sleeve=sleeve, hem=length, rise=0.3, flare_m=u(0.04, 0.10) + 0.18 * length)
    else:
        bottom = str(rng.choice(BOTTOMS, p=[0.3, 0.3, 0.22, 0.18]))
        if bottom == "trousers_tight":
            add(bottom, thickness_m=u(0.002, 0.005), wrinkle_m=u(0.0008, 0.002),
                hem=u(0.93, 1.0), rise=u(0.15, 0.3))
        elif bottom == "trousers_loose":
            add(bottom, thickness_m=u(0.008, 0.02), loose_m=u(0.01, 0.04),
                wrinkle_m=u(0.002, 0.005), hem=u(0.93, 1.0), rise=u(0.2, 0.32))
        elif bottom == "shorts":
            add(bottom, thickness_m=u(0.004, 0.012), loose_m=u(0.0, 0.025),
                wrinkle_m=u(0.001, 0.004), hem=u(0.12, 0.42), rise=u(0.15, 0.3))
        else:
            add(bottom, thickness_m=u(0.003, 0.006), wrinkle_m=u(0.001, 0.003),
                hem=u(0.25, 0.9), rise=u(0.22, 0.32), flare_m=u(0.03, 0.15))
        top = str(rng.choice(TOPS, p=[0.2, 0.35, 0.25, 0.2]))
        sleeve = {"tank": 0.0, "tee": u(0.2, 0.45), "long_sleeve": u(0.85, 0.97),
                  "shirt": u(0.88, 0.97)}[top]
        loose = u(0.0, 0.012) if top in ("tank", "long_sleeve") else u(0.005, 0.03)
        add(top, thickness_m=u(0.003, 0.008), loose_m=loose, wrinkle_m=u(0.001, 0.004),
            sleeve=sleeve, hem=u(-0.12, 0.15))
    if rng.random() < 0.25:
        if rng.random() < 0.5:
            add("coat", thickness_m=u(0.015, 0.025), loose_m=u(0.005, 0.02),
                wrinkle_m=u(0.002, 0.005), sleeve=u(0.9, 0.98), hem=u(0.3, 0.75),
                flare_m=u(0.02, 0.06))
        else:
            add("jacket", thickness_m=u(0.012, 0.022), loose_m=u(0.005, 0.02),
                wrinkle_m=u(0.002, 0.005), sleeve=u(0.9, 0.98), hem=u(-0.15, 0.05))
    if rng.random() < 0.9:
        add("shoes", thickness_m=u(0.006, 0.012), wrinkle_m=0.0005)
        garments[-1].pattern.kind = "solid"
    return garments


def drape_outfit(garments: list[Garment], rng: np.random.Generator) -> list[Garment]:
    """The same outfit made of cloth rather than offset layers (a new list; the input is
    left as it is).

    Every garment but shoes gets a tension span, a gravity sag and compression folds in
    proportion to its ease (:mod:`icon.synth.drape`); and the structure real clothes have:
    collars and open fronts with lapels (shirts, jackets, coats), patch pockets, belts,
    cuffs; a top is sometimes tucked into the bottom; and accessories are added
    sometimes: a tie over a shirt, a scarf, a hood on a long-sleeved top.
    Draws only from ``rng``, so the outfit :func:`sample_outfit` drew is unchanged.
    """
    u = rng.uniform
    out = [dataclasses.replace(g) for g in garments]
    kinds = [g.kind for g in out]
    for g in out:
        if g.kind == "shoes":
            continue
        ease = g.loose_m + g.thickness_m
        tight = g.kind in ("trousers_tight", "tank")
        g.tension = float(u(0.4, 0.8) if tight else u(0.75, 1.0))
        if not tight and g.kind not in ACCESSORIES:
            g.hang_slope = float(u(0.05, 1.0) / (1.0 + 40.0 * g.loose_m))
            g.stretch_slope = float(u(0.3, 1.2))
        g.span_m = float(u(0.02, 0.045) if tight else u(0.05, 0.09) + 1.5 * ease)
        g.sag_m = float(u(0.0, 1.0) * (0.004 + 1.2 * g.loose_m))
        g.fold_wavelength_m = float(u(0.03, 0.07))
        if g.kind == "shirt":
            g.collar_m = float(u(0.025, 0.045))
            if rng.random() < 0.5:
                g.open_m, g.button_h = float(u(0.025, 0.06)), float(u(0.7, 0.85))
            g.pockets = int(rng.random() < 0.4)
            g.cuff_m = float(u(0.03, 0.06)) if g.sleeve > 0.8 else 0.0
        elif g.kind in OUTERWEAR:
            g.collar_m = float(u(0.03, 0.07)) if rng.random() < 0.8 else 0.0
            if rng.random() < 0.7:
                g.open_m = float(u(0.06, 0.12))
                g.button_h = float(u(0.2, 0.5)) if rng.random() < 0.6 else -1.0
                g.lapel_m = float(u(0.04, 0.08)) if g.collar_m > 0 else 0.0
            g.pockets = 2 if rng.random() < 0.7 else 0
            g.cuff_m = float(u(0.0, 0.06))
        elif g.kind in ("trousers_tight", "trousers_loose", "shorts", "skirt"):
            g.belt_m = float(u(0.025, 0.045)) if rng.random() < 0.35 else 0.0
            g.pockets = 1 if rng.random() < 0.5 else 0
            g.cuff_m = float(u(0.02, 0.05)) if rng.random() < 0.3 else 0.0
        elif g.kind == "long_sleeve":
            g.cuff_m = float(u(0.03, 0.06)) if rng.random() < 0.5 else 0.0

    def add(kind, **kw):
        out.append(Garment(kind=kind, pattern=_random_pattern(rng), rank=0,
                           seed=int(rng.integers(2**31)), **kw))

    top = next((g for g in out if g.kind in TOPS), None)
    bottom = next((g for g in out if g.kind in BOTTOMS), None)
    if top is not None and bottom is not None and rng.random() < 0.3:  # tucked in
        top.hem = min(top.hem, bottom.rise - 0.12)
        out.remove(bottom)
        out.insert(out.index(top) + 1, bottom)
    if top is not None and top.kind == "long_sleeve" and "coat" not in kinds and \
            rng.random() < 0.3:
        add("hood", thickness_m=float(u(0.015, 0.03)), loose_m=0.0, wrinkle_m=0.004,
            sleeve=0.0, hem=0.0, rise=0.0, flare_m=0.0, span_m=0.06, sag_m=0.01,
            fold_wavelength_m=float(u(0.03, 0.05)))
    if top is not None and top.kind == "shirt" and rng.random() < 0.35:
        add("tie", thickness_m=top.thickness_m + float(u(0.004, 0.007)), loose_m=0.0,
            wrinkle_m=0.0005, sleeve=0.0, hem=float(u(0.25, 0.4)), rise=0.0, flare_m=0.0,
            open_m=float(u(0.035, 0.05)))
        out.insert(out.index(top) + 1, out.pop())  # under any jacket
    if rng.random() < (0.3 if any(k in OUTERWEAR for k in kinds) else 0.06):
        add("scarf", thickness_m=float(u(0.02, 0.04)), loose_m=0.0, wrinkle_m=0.004,
            sleeve=0.0, hem=float(u(0.3, 0.8)), rise=0.0, flare_m=0.0, span_m=0.05,
            sag_m=0.01, fold_wavelength_m=float(u(0.03, 0.06)))
    shoes = [g for g in out if g.kind == "shoes"]
    out = [g for g in out if g.kind != "shoes"] + shoes
    for rank, g in enumerate(out):
        g.rank = rank
    return out


class _BodyCoordinates:
    """Per-vertex body coordinates of the rest mesh (torso height, arm and leg fractions)."""

    def __init__(self, body, rest_vertices: np.ndarray, rest_joints: np.ndarray):
        names = body.all_joint_names
        labels = np.asarray(body.part_labels)
        parts = body.part_names
        j = {n: rest_joints[names.index(n)] for n in names}
        self.hip_z = 0.5 * (j["upperleg01.L"][2] + j["upperleg01.R"][2])
        self.neck_z = j["neck01"][2]
        z = rest_vertices[:, 2]
        self.torso_h = (z - self.hip_z) / (self.neck_z - self.hip_z)
        self.arm = np.full(len(z), np.nan)
        self.leg = np.full(len(z), np.nan)
        for side, s in (("L", "l"), ("R", "r")):
            shoulder, wrist = j[f"upperarm01.{side}"], j[f"wrist.{side}"]
            axis = wrist - shoulder
            arm = np.isin(labels, [parts.index(f"upper_arm_{s}"), parts.index(f"lower_arm_{s}"),
                                   parts.index(f"hand_{s}")])
            self.arm[arm] = (rest_vertices[arm] - shoulder) @ axis / (axis @ axis)
            hip, ankle = j[f"upperleg01.{side}"], j[f"foot.{side}"]
            leg = np.isin(labels, [parts.index(f"upper_leg_{s}"), parts.index(f"lower_leg_{s}"),
                                   parts.index(f"foot_{s}")])
            self.leg[leg] = (hip[2] - rest_vertices[leg, 2]) / (hip[2] - ankle[2])
        self.labels, self.parts = labels, parts
        self.x = rest_vertices[:, 0] - rest_vertices[self.part_mask("torso"), 0].mean()
        self.neck = j["neck01"]

    def part_mask(self, *names: str) -> np.ndarray:
        return np.isin(self.labels, [self.parts.index(n) for n in names])


def _sharpen(c: np.ndarray) -> np.ndarray:
    t = np.clip((c - COVER_LO) / (COVER_HI - COVER_LO), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class ClothedBody:
    """The clothed-person field of one posed body and outfit.

    Args:
        body: the anny :class:`~icon.body.BodyModel` (part labels, joint names, faces).
        vertices: (V, 3) posed vertices, body frame, metres.
        rest_vertices: (V, 3) the same body's rest-pose vertices.
        joints: (J_all, 3) posed joint positions; rest_joints: the same at rest.
        root_rotation: (3, 3) posed rotation of the root (its z column is the pelvis' up).
        garments: the outfit (:func:`sample_outfit`).
        hair: optional :class:`Hair`.
        skin_rgb: (3,) skin colour.
    """

    def __init__(self, body, vertices, rest_vertices, joints, rest_joints, root_rotation,
                 garments: list[Garment], hair: Hair | None, skin_rgb):
        self.faces = np.asarray(body.faces)
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.rest = np.asarray(rest_vertices, dtype=np.float64)
        self.garments = list(garments)
        self.hair = hair
        self.skin_rgb = np.asarray(skin_rgb, dtype=np.float32)
        self.query = MeshQuery(self.vertices, self.faces)
        self.coords = _BodyCoordinates(body, self.rest, np.asarray(rest_joints))
        names = body.all_joint_names
        self._joints = {n: np.asarray(joints)[names.index(n)] for n in names}
        self._rest_joints = {n: np.asarray(rest_joints)[names.index(n)] for n in names}
        self._up = np.asarray(root_rotation)[:, 2]
        self._rest_normals = vertex_normals_np(self.rest, self.faces)
        self.front = self._rest_normals[:, 1] < 0.0  # the body faces -Y
        adjacency = vertex_adjacency(self.faces, len(self.rest))
        self._adjacency, self._gap_cache = adjacency, {}
        layers = self._layer_tables()
        n = len(self.rest)
        cover = np.stack([c for c, _ in layers], 1) if layers else np.zeros((n, 0))
        thick = np.stack([t for _, t in layers], 1) if layers else np.zeros((n, 0))
        if layers:
            cover = smooth_vertex_values(cover, self.faces, COVERAGE_SMOOTHING, adjacency)
            thick = smooth_vertex_values(thick, self.faces, COVERAGE_SMOOTHING, adjacency)
            for i, layer in enumerate(self._layers()):
                if isinstance(layer, Garment):
                    more, extra = smooth_vertex_values(np.stack(self._structure(layer), 1),
                                                       self.faces, STRUCTURE_SMOOTHING,
                                                       adjacency).T
                    cover[:, i] = np.maximum(cover[:, i], more)
                    thick[:, i] += extra
        self.cover = _sharpen(cover).astype(np.float32)  # (V, L)
        if any(isinstance(g, Garment) and (g.span_m > 0 or g.sag_m > 0 or g.fold_wavelength_m > 0)
               for g in self._layers()):
            thick = self._drape(thick, adjacency)
        self.thick = thick.astype(np.float32)  # (V, L)
        self._wrinkles = [self._wrinkle_waves(layer) for layer in self._layers()]
        self._volumes = [g for g in self.garments if g.has_volume]
        self._legs = self._leg_chains() if self._volumes else None

    def bounds(self, margin_m: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
        """(3,), (3,) box that contains the clothed surface: the posed body's box grown by
        the thickest layer, the widest volume flare and ``margin_m``."""
        grow = float(self.thick.max()) if self.thick.size else 0.0
        grow += max((g.wrinkle_m for g in self.garments), default=0.0)
        for g in self._volumes:
            flutes = FLUTE_GAIN if g.sag_m > 0 or g.fold_wavelength_m > 0 else 0.0
            reach = SKIRT_HIP_RADIUS_M + g.thickness_m + g.flare_m
            grow = max(grow, reach + flutes * float(np.ptp(self.vertices[:, 2])))
        lo, hi = self.vertices.min(0), self.vertices.max(0)
        return lo - grow - margin_m, hi + grow + margin_m

    def _drape(self, thick: np.ndarray, adjacency) -> np.ndarray:
        """Per-layer thickness of the garments as cloth over the posed body (tension,
        gravity, compression folds: :mod:`icon.synth.drape`); each layer stays outside
        the layers under it wherever both cover the body."""
        normals = vertex_normals_np(self.vertices, self.faces)
        amount, direction = principal_compression(self.rest, self.vertices, self.faces,
                                                  adjacency=adjacency)
        thick = thick.copy()
        envelope = np.full(len(self.rest), -np.inf)
        for i, layer in enumerate(self._layers()):
            covered = self.cover[:, i] > 0.05
            if isinstance(layer, Garment) and layer.kind != "shoes":
                t = thick[:, i]
                if layer.tension > 0:
                    gap = self._hull_gap(layer.hang_slope if layer.hang_slope >= 0 else None,
                                         layer.stretch_slope if layer.stretch_slope >= 0
                                         else None)
                    t = t + layer.tension * np.minimum(gap, MAX_GAP_M)
                t = drape_thickness(self.vertices, normals, t, covered, adjacency,
                                    span_m=layer.span_m, sag_m=layer.sag_m)
                if layer.fold_wavelength_m > 0:
                    t = t + compression_folds(self.rest, amount, direction,
                                              wavelength_m=layer.fold_wavelength_m,
                                              ease_m=layer.loose_m + layer.thickness_m,
                                              seed=layer.seed)
                thick[:, i] = np.where(covered, np.maximum(t, envelope + LAYER_STEP_M), t)
            envelope = np.where(self.cover[:, i] > 0.5, np.maximum(envelope, thick[:, i]),
                                envelope)
        return thick

    def _hull_gap(self, slope: float | None, rise: float | None) -> np.ndarray:
        """(V,) rest-pose depth of every vertex inside the convex hull of its part's cross
        section (:func:`icon.synth.drape.hull_gap`): the torso cut across the vertical
        from the neck down, each arm across its axis from the shoulder, each leg from the
        hip; hanging with ``slope`` and stretched with ``rise`` (None: neither). Smoothed
        over the mesh."""
        key = (slope, rise)
        if key in self._gap_cache:
            return self._gap_cache[key]
        c, j = self.coords, self._rest_joints
        gap = np.zeros(len(self.rest))
        chains = [(("torso",), j["neck01"], np.array([0.0, 0.0, -1.0]))]
        for side, s in (("L", "l"), ("R", "r")):
            chains.append(((f"upper_arm_{s}", f"lower_arm_{s}"), j[f"upperarm01.{side}"],
                           j[f"wrist.{side}"] - j[f"upperarm01.{side}"]))
            chains.append(((f"upper_leg_{s}", f"lower_leg_{s}"), j[f"upperleg01.{side}"],
                           j[f"foot.{side}"] - j[f"upperleg01.{side}"]))
        for parts, origin, axis in chains:
            sel = c.part_mask(*parts)
            gap[sel] = hull_gap(self.rest[sel], origin, axis, slope=slope, rise=rise)
        # at the neckline fabric lies on the collarbones: the hull of the shoulders' slices
        # would otherwise hang a bib over the upper chest
        gap *= np.where(c.part_mask("torso"), np.clip((1.0 - c.torso_h) / NECKLINE_TAPER,
                                                      0.0, 1.0), 1.0)
        gap = smooth_vertex_values(gap, self.faces, STRUCTURE_SMOOTHING, self._adjacency)
        self._gap_cache[key] = gap
        return gap

    # ---- layers ---------------------------------------------------------------------
    def _layers(self) -> list[Garment | Hair]:
        return self.garments + ([self.hair] if self.hair is not None else [])

    def layer_names(self) -> list[str]:
        return [g.kind if isinstance(g, Garment) else f"hair_{g.style}" for g in self._layers()]

    def _layer_tables(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per layer: (coverage (V,) in {0,1}, thickness (V,) metres) on the rest mesh."""
        c = self.coords
        out = []
        for rank, g in enumerate(self._layers()):
            if isinstance(g, Hair):
                out.append(self._hair_table(g))
                continue
            cover = np.zeros(len(self.rest), dtype=bool)
            ramp = np.zeros(len(self.rest))
            torso = c.part_mask("torso")
            if g.kind in TOPS + OUTERWEAR + ("dress",):
                hem = g.hem if g.kind != "dress" else -0.05
                hem = min(hem, 0.0) if g.kind == "coat" else hem
                cover |= torso & (c.torso_h >= hem)
                ramp = np.where(torso, np.clip((0.6 - c.torso_h) / (0.6 - hem + 1e-6), 0, 1), ramp)
                arm = np.nan_to_num(c.arm, nan=9.0)
                cover |= arm <= g.sleeve
                ramp = np.where(arm <= 1.0, np.clip(arm / max(g.sleeve, 1e-3), 0, 1), ramp)
            if g.kind in BOTTOMS:
                cover |= torso & (c.torso_h <= g.rise)
                if g.kind != "skirt":
                    leg = np.nan_to_num(c.leg, nan=9.0)
                    cover |= (leg <= g.hem) & ~c.part_mask("foot_l", "foot_r")
                    ramp = np.where(leg <= 1.0, np.clip(leg / max(g.hem, 1e-3), 0, 1), ramp)
            if g.kind == "shoes":
                leg = np.nan_to_num(c.leg, nan=-9.0)
                cover |= c.part_mask("foot_l", "foot_r") | (leg >= 0.96)
                normals = self._rest_normals
                ramp = np.clip(-normals[:, 2] * 2.0 - 0.6, 0.0, 1.0)  # the sole
                thickness = g.thickness_m + 0.02 * ramp
                out.append((cover.astype(np.float64), thickness + rank * LAYER_STEP_M))
                continue
            if g.kind in ACCESSORIES:
                cover = self._accessory_cover(g)
            elif g.open_m > 0:
                cover &= ~self._opening(g)
            thickness = g.thickness_m + g.loose_m * ramp ** 1.5 + rank * LAYER_STEP_M
            out.append((cover.astype(np.float64), thickness))
        return out

    # ---- structure (drape_outfit) ---------------------------------------------------
    def _front_half_width(self, g: Garment) -> np.ndarray:
        """(V,) half-width of an open front at each vertex's torso height (metres): a V
        from ``open_m`` at the neck to 0 at ``button_h``, or a straight opening below it
        when the front is open to the hem."""
        h = self.coords.torso_h
        v = g.open_m * np.clip((h - g.button_h) / max(1.0 - g.button_h, 1e-3), 0.0, 1.0)
        if g.button_h < -0.5:
            v = np.maximum(v, 0.3 * g.open_m)
        return v

    def _opening(self, g: Garment) -> np.ndarray:
        c = self.coords
        return c.part_mask("torso") & self.front & (np.abs(c.x) < self._front_half_width(g))

    def _neck_band(self, height_m: float) -> np.ndarray:
        """Vertices of the neck from its base up to ``height_m`` above it (no chin)."""
        c = self.coords
        d = self.rest - c.neck
        radial = np.hypot(d[:, 0], d[:, 1])
        return (d[:, 2] > -0.03) & (d[:, 2] < height_m) & (radial < 0.085) & \
            c.part_mask("torso", "head") & ~((d[:, 1] < -0.03) & (d[:, 2] > 0.02))

    def _accessory_cover(self, g: Garment) -> np.ndarray:
        c = self.coords
        torso = c.part_mask("torso")
        if g.kind == "tie":  # a strip down the front centre, widening to the tip
            h = c.torso_h
            width = np.where(h > 0.9, 0.02, g.open_m * (0.5 + 0.5 * (0.9 - h) / 0.6))
            return (torso & self.front & (h > g.hem) & (h < 1.0) & (np.abs(c.x) < width)) | \
                (self._neck_band(0.02) & self.front)
        if g.kind == "scarf":  # wound round the neck, one end hanging in front
            end = torso & self.front & (c.torso_h > g.hem) & (c.torso_h < 0.95) & \
                (c.x > 0.02) & (c.x < 0.11)
            return self._neck_band(0.06) | (torso & (c.torso_h > 0.9)) | end
        if g.kind == "hood":  # bunched on the upper back and round the back of the neck
            back = ~self.front
            return (torso & back & (c.torso_h > 0.72) & (np.abs(c.x) < 0.16)) | \
                (self._neck_band(0.05) & back)
        raise ValueError(f"not an accessory: {g.kind!r}")

    def _structure(self, g: Garment) -> tuple[np.ndarray, np.ndarray]:
        """(V,) extra coverage and (V,) extra thickness (metres) of a garment's lapels,
        collar, pockets, belt and cuffs, before the sharper smoothing of structures."""
        c = self.coords
        n = len(self.rest)
        extra_cover = np.zeros(n, dtype=bool)
        extra = np.zeros(n)
        torso = c.part_mask("torso")
        h = c.torso_h
        if g.lapel_m > 0 and g.open_m > 0:
            w = self._front_half_width(g)
            band = torso & self.front & (np.abs(c.x) >= w) & (np.abs(c.x) < w + g.lapel_m) & \
                (h > max(g.button_h, 0.0) + 0.05) & (h < 0.97)
            extra[band] += LAPEL_M
        if g.collar_m > 0:
            collar = self._neck_band(g.collar_m)
            if g.open_m > 0:
                collar &= ~(self.front & (np.abs(c.x) < 0.5 * g.open_m + 0.01))
            extra_cover |= collar
            extra[collar] += COLLAR_STANDOFF_M
        if g.pockets:
            if g.kind in OUTERWEAR:  # a pair at the hips
                box = torso & self.front & (h > 0.02) & (h < 0.2) & \
                    (np.abs(c.x) > 0.05) & (np.abs(c.x) < 0.15)
            elif g.kind in TOPS:  # a chest pocket on the left
                box = torso & self.front & (h > 0.62) & (h < 0.76) & (c.x > 0.04) & (c.x < 0.13)
            else:  # back pockets
                box = torso & ~self.front & (h > g.rise - 0.3) & (h < g.rise - 0.12) & \
                    (np.abs(c.x) > 0.03) & (np.abs(c.x) < 0.14)
            extra[box] += POCKET_M
        if g.belt_m > 0:
            span = g.belt_m / max(c.neck_z - c.hip_z, 1e-3)
            extra[torso & (h <= g.rise) & (h > g.rise - span)] += BELT_M
        if g.cuff_m > 0:
            if g.kind in BOTTOMS:
                leg = np.nan_to_num(c.leg, nan=9.0)
                span = g.cuff_m / 0.85
                extra[(leg <= g.hem) & (leg > g.hem - span)] += CUFF_M
            else:
                arm = np.nan_to_num(c.arm, nan=9.0)
                span = g.cuff_m / 0.55
                extra[(arm <= g.sleeve) & (arm > g.sleeve - span)] += CUFF_M
        return extra_cover.astype(np.float64), extra

    def _hair_table(self, hair: Hair) -> tuple[np.ndarray, np.ndarray]:
        """Scalp coverage with a hairline that depends on the azimuth around the head:
        high at the forehead, above the ears on the sides, low at the nape; long hair also
        covers the upper back."""
        c = self.coords
        head = c.part_mask("head")
        rest = self.rest
        top = rest[head, 2].max()
        centre = rest[head].mean(0)
        azimuth = np.abs(np.degrees(np.arctan2(rest[:, 0] - centre[0],
                                               -(rest[:, 1] - centre[1]))))  # 0 = the face
        nape_drop = {"short_cap": 0.0, "medium": 0.04, "long": 0.06}[hair.style]
        line = np.interp(azimuth, HAIRLINE_AZIMUTH_DEG,
                         top - np.asarray(HAIRLINE_DROP_M) - np.array([0, 0, 0, 1, 1]) * nape_drop)
        cover = head & (rest[:, 2] > line)
        ramp = np.zeros(len(rest))
        if hair.style == "long":
            end_z = c.neck_z - hair.length_m
            on_back = (rest[:, 1] > centre[1]) & (rest[:, 2] > end_z) & \
                c.part_mask("head", "torso") & (np.abs(rest[:, 0]) < LONG_HAIR_HALF_WIDTH_M)
            cover |= on_back
            ramp = np.clip((c.neck_z - rest[:, 2]) / max(hair.length_m, 1e-3), 0, 1)
        thickness = hair.thickness_m * (1.0 - 0.6 * ramp) + len(self.garments) * LAYER_STEP_M
        return cover.astype(np.float64), thickness

    def _wrinkle_waves(self, layer):
        amp = layer.wrinkle_m if isinstance(layer, Garment) else 0.35 * layer.thickness_m
        rng = np.random.default_rng(layer.seed)
        k = rng.normal(size=(WRINKLE_WAVES, 3))
        if isinstance(layer, Hair):
            k[:, 2] *= 0.15  # strands: grooves that run downwards
        k /= np.linalg.norm(k, axis=1, keepdims=True)
        wavelength = rng.uniform(*WRINKLE_WAVELENGTH_M, size=(WRINKLE_WAVES, 1))
        k *= 2.0 * math.pi / wavelength
        phase = rng.uniform(0.0, 2.0 * math.pi, WRINKLE_WAVES)
        weight = wavelength[:, 0] / WRINKLE_WAVELENGTH_M[1]  # amplitude ~ wavelength
        weight *= amp / np.sqrt((weight ** 2).sum() / 2.0)
        return k, phase, weight

    def _wrinkle(self, i: int, u: np.ndarray) -> np.ndarray:
        k, phase, weight = self._wrinkles[i]
        return np.sin(u @ k.T + phase) @ weight

    # ---- the volume that bridges the legs ------------------------------------------
    def _leg_chains(self):
        pelvis = self._joints["spine05"]
        chains = []
        for side in ("L", "R"):
            pts = np.stack([self._joints[f"upperleg01.{side}"], self._joints[f"lowerleg01.{side}"],
                            self._joints[f"foot.{side}"]])
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
            t = np.linspace(0.0, 1.0, LEG_SAMPLES)
            chain = np.stack([np.interp(t, s, pts[:, d]) for d in range(3)], 1)
            h = (chain - pelvis) @ self._up
            chains.append((chain, np.minimum.accumulate(h)))  # heights decrease downwards
        rest_hip = 0.5 * (self._rest_joints["upperleg01.L"] + self._rest_joints["upperleg01.R"])
        return pelvis, chains, rest_hip

    def _volume_field(self, g: Garment, p: np.ndarray) -> np.ndarray:
        """(N,) field of a skirt-like volume, metres, negative inside.

        Cross-sections perpendicular to the pelvis' up axis are stadiums around the segment
        joining the two legs at that height. Below the hip joints the radius flares towards
        the hem; above them the segment shrinks to the centre and the radius to zero at the
        waistband, so the volume tucks into the body (whose offset layer is the waistband).
        """
        pelvis, chains, _ = self._legs
        c = self.coords
        up = self._up
        h = (p - pelvis) @ up
        h_top = g.rise * (c.neck_z - c.hip_z)
        hip_h = np.mean([hs[0] for _, hs in chains])
        hem_h = np.mean([np.interp(g.hem, np.linspace(0, 1, LEG_SAMPLES), hs)
                         for _, hs in chains])
        ends = []
        for chain, hs in chains:  # chain point at each query height (heights decrease)
            ends.append(np.stack([np.interp(-h, -hs, chain[:, d]) for d in range(3)], 1))
        centre = 0.5 * (ends[0] + ends[1])
        above = np.clip((h - hip_h) / max(h_top - hip_h, 1e-3), 0.0, 1.0)[:, None]
        a = ends[0] + (centre - ends[0]) * above
        b = ends[1] + (centre - ends[1]) * above

        def flat(x):  # horizontal part relative to the pelvis
            x = x - pelvis
            return x - np.outer(x @ up, up)

        q, a, b = flat(p), flat(a), flat(b)
        ab = b - a
        t = np.clip(((q - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-9), 0.0, 1.0)
        dist = np.linalg.norm(q - (a + t[:, None] * ab), axis=1)
        below = np.clip((hip_h - h) / max(hip_h - hem_h, 1e-3), 0.0, 1.0)
        radius = (SKIRT_HIP_RADIUS_M + g.thickness_m) * (1.0 - above[:, 0]) + \
            g.flare_m * below ** 1.3
        if g.sag_m > 0 or g.fold_wavelength_m > 0:  # cloth: hanging flutes below the hip
            e1 = flat(pelvis + np.array([1.0, 0.0, 0.0]))
            e1 = e1[0] / max(np.linalg.norm(e1[0]), 1e-9)
            e2 = np.cross(up, e1)
            m = q - 0.5 * (a + b)
            theta = np.arctan2(m @ e2, m @ e1)
            rng = np.random.default_rng(g.seed)
            count = int(rng.integers(*FLUTE_COUNT))
            phase = count * theta + rng.uniform(0, 2 * math.pi) + 2.0 * np.sin(3.0 * h)
            radius = radius + FLUTE_GAIN * np.clip(hip_h - h, 0.0, None) * fold_profile(phase)
        return np.maximum.reduce([dist - radius, h - h_top, hem_h - h])

    # ---- the field -----------------------------------------------------------------
    def _thickness(self, cp) -> tuple[np.ndarray, np.ndarray]:
        """(N, L) per-layer thickness at the closest points and (N, 3) rest positions."""
        u = cp.interpolate(self.rest)
        cover = cp.interpolate(self.cover)
        thick = cp.interpolate(self.thick)
        waves = np.stack([self._wrinkle(i, u) for i in range(len(self._wrinkles))], 1) \
            if self._wrinkles else np.zeros_like(thick)
        return cover * np.maximum(thick + waves, MIN_FABRIC_M), u, cover

    def field(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed field at (N, 3) body-frame points, metres, negative inside."""
        cp = self.query.closest(points, sign=True)
        layer_t, _, _ = self._thickness(cp)
        t = layer_t.max(axis=1) if layer_t.shape[1] else np.zeros(len(points))
        f = cp.signed_distance - np.maximum(t, 0.0)
        for g in self._volumes:
            f = _smooth_min(f, self._volume_field(g, points), SMOOTH_UNION_M)
        return f.astype(np.float32)

    def layer_at(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which layer the surface at each point belongs to, and the rest position there.

        Returns:
            owner: (N,) int64, index into :meth:`layer_names`, or -1 for skin.
            u: (N, 3) rest-pose position of the closest body point.
        """
        cp = self.query.closest(points, sign=True)
        layer_t, u, cover = self._thickness(cp)
        owner = np.full(len(points), -1, dtype=np.int64)
        if layer_t.shape[1]:
            present = cover > 0.5
            best = np.where(present, layer_t, -1.0).argmax(axis=1)
            owner = np.where(present.any(axis=1), best, -1)
            f_off = cp.signed_distance - layer_t.max(axis=1)
            for g in self._volumes:
                f_vol = self._volume_field(g, points)
                owner = np.where(f_vol < f_off, self.garments.index(g), owner)
                f_off = np.minimum(f_off, f_vol)
        return owner, u

    def colors(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) float32 albedo in [0, 1] at points on (or near) the clothed surface."""
        owner, u = self.layer_at(points)
        rgb = np.broadcast_to(self.skin_rgb, (len(points), 3)).astype(np.float32).copy()
        for i, layer in enumerate(self._layers()):
            sel = owner == i
            if not sel.any():
                continue
            if isinstance(layer, Garment):
                rgb[sel] = layer.pattern.evaluate(u[sel])
            else:
                shade = 0.85 + 0.3 * _smooth_noise(u[sel] / 0.01, layer.seed)[:, None]
                rgb[sel] = (np.asarray(layer.rgb) * shade).clip(0, 1)
        return rgb


def _smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum: min(a, b) rounded over a band of width ``k``."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)
