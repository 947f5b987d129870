"""Subject sampling for synthetic data: anny phenotype, skin tone and hair.

Phenotype
---------
The six anny phenotypes (each in [0, 1]; see :mod:`icon.body.anny_body`):

- gender: a mixture around male (0) and female (1), a few in between;
- age: teenagers to elderly, from :data:`AGE_RANGE` (anny's anchors: 1/3 child, 2/3 young
  adult, 1 old; a teenager is about 0.5), weighted towards adults;
- muscle, weight: thin to heavy, Beta-distributed over the whole range;
- height: chosen for a target stature. anny's height phenotype is relative to age and
  gender (at age 2/3 a man of height 0.5 is 1.91 m, a woman 1.77 m), so the sampler draws
  a stature in metres (adults :data:`ADULT_STATURE_RANGE_M`, teenagers a little shorter)
  and inverts :func:`stature_m`, a table measured on anny. The table is exact to a few
  millimetres except where old age meets high muscle and weight (anny's combined
  blendshapes add up to ~10 cm there); given the ``body``, the samplers measure the
  stature and correct the height instead (:func:`measure_stature`, two forward passes);
- proportions: Beta-distributed around the middle.

Colours are sRGB in [0, 1]. Skin tones interpolate a palette from very light to very
dark (:data:`SKIN_PALETTE`), drawn uniformly along it so every tone is equally common,
with a little noise. Hair (:class:`HairSpec`) is a style a later geometry step can build
(a cap, hair to the chin, hair past the shoulders, a ponytail, or none) with a length and
a thickness in metres and a natural colour that greys with age.

Splits use the same seed streams as the poses (:func:`icon.synth.splits.split_kind_rng` with
kind "subject"), independent of the pose of the same sample.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from icon.image import linear_to_srgb, srgb_to_linear
from icon.synth.splits import SPLITS, split_kind_rng

if TYPE_CHECKING:
    from icon.body.model import BodyModel

__all__ = ["ADULT_STATURE_RANGE_M", "AGE_RANGE", "HAIR_STYLES", "PHENOTYPE_NAMES",
           "SKIN_PALETTE", "SPLITS", "HairSpec", "SubjectSample", "height_for_stature",
           "measure_stature", "sample_split_subject", "sample_subject", "skin_colour",
           "stature_m"]

PHENOTYPE_NAMES: tuple[str, ...] = ("gender", "age", "muscle", "weight", "height",
                                    "proportions")
_GENDER, _AGE, _MUSCLE, _WEIGHT, _HEIGHT, _PROPORTIONS = range(6)

# ------------------------------------------------------------------ stature
#: anny phenotype anchors of the stature table below
_TABLE_GENDERS = np.array([0.0, 0.5, 1.0])
_TABLE_AGES = np.array([0.5, 7.0 / 12.0, 2.0 / 3.0, 5.0 / 6.0, 1.0])
#: stature (metres, vertical extent of the zero-pose mesh) at height 0 and at height 1,
#: [gender, age], measured on anny 0.6.2 with muscle, weight and proportions at 0.5.
#: Stature is linear in height to < 2 mm; muscle and weight change it by < 1 mm, and
#: proportions by < 1 cm. tests/synth/test_subjects.py checks the table against anny.
_STATURE_AT_HEIGHT_0 = np.array([
    [1.187, 1.277, 1.368, 1.350, 1.335],
    [1.117, 1.205, 1.294, 1.279, 1.268],
    [1.054, 1.142, 1.231, 1.220, 1.217],
])
_STATURE_AT_HEIGHT_1 = np.array([
    [2.207, 2.333, 2.460, 2.445, 2.431],
    [2.136, 2.260, 2.385, 2.372, 2.360],
    [2.069, 2.192, 2.317, 2.304, 2.298],
])

#: statures (metres) adults are drawn from
ADULT_STATURE_RANGE_M = (1.50, 1.95)
#: mean adult stature of men and of women (metres) and the spread around it
_MEAN_STATURE_M = {"male": 1.76, "female": 1.63}
_STATURE_SD_M = 0.08
#: teenagers (age 0.5) are this much shorter than adults, linearly to none at age 2/3
_TEEN_STATURE_FACTOR = 0.92
_ADULT_AGE = 2.0 / 3.0

#: range of the age phenotype: a teenager (0.5) to old (1)
AGE_RANGE = (0.5, 1.0)
#: age mixture: (probability, low, high)
_AGE_MIXTURE = ((0.15, 0.5, 0.6), (0.6, 0.6, 0.85), (0.25, 0.85, 1.0))
#: probability of a gender in between (uniform), else around male or female
_ANDROGYNOUS_PROBABILITY = 0.06
_GENDER_SD = 0.1
#: Beta parameters of muscle, weight and proportions
_MUSCLE_BETA = (1.4, 1.4)
_WEIGHT_BETA = (1.3, 1.5)
_PROPORTIONS_BETA = (2.0, 2.0)


def _table(table: np.ndarray, gender: float, age: float) -> float:
    per_gender = np.array([np.interp(age, _TABLE_AGES, row) for row in table])
    return float(np.interp(gender, _TABLE_GENDERS, per_gender))


def stature_m(gender: float, age: float, height: float) -> float:
    """anny's stature (metres) for phenotypes gender, age, height (each in [0, 1]), from the
    measured table (bilinear in gender and age, linear in height)."""
    lo = _table(_STATURE_AT_HEIGHT_0, gender, age)
    hi = _table(_STATURE_AT_HEIGHT_1, gender, age)
    return lo + height * (hi - lo)


def height_for_stature(gender: float, age: float, stature: float) -> float:
    """The height phenotype that gives ``stature`` metres by the table (clipped to [0, 1])."""
    lo = _table(_STATURE_AT_HEIGHT_0, gender, age)
    hi = _table(_STATURE_AT_HEIGHT_1, gender, age)
    return float(np.clip((stature - lo) / (hi - lo), 0.0, 1.0))


def measure_stature(body: BodyModel, phenotypes: np.ndarray) -> np.ndarray:
    """(B,) statures (metres): vertical extent of the zero-pose mesh of (B, 6) phenotypes."""
    import torch  # lazy: torch (1.5 s) for this one function; the sampler is numpy

    p = body.default_params(len(phenotypes))
    p.shape = torch.as_tensor(np.asarray(phenotypes), dtype=body.dtype, device=body.device)
    with torch.no_grad():
        z = body(p).vertices[..., 2]
    return (z.max(dim=1).values - z.min(dim=1).values).double().cpu().numpy()


#: height step of the secant that calibrates the height on the body
_HEIGHT_STEP = 0.05


def _calibrate_height(body: BodyModel, phenotype: np.ndarray, stature: float
                      ) -> tuple[float, float]:
    """(height, measured stature) that give ``stature`` on ``body``: one secant step from
    the phenotype's height (stature is linear in height for fixed other phenotypes)."""
    h0 = float(phenotype[_HEIGHT])
    h1 = h0 + _HEIGHT_STEP if h0 + _HEIGHT_STEP <= 1.0 else h0 - _HEIGHT_STEP
    pair = np.stack([phenotype, phenotype]).astype(np.float64)
    pair[1, _HEIGHT] = h1
    s0, s1 = measure_stature(body, pair)
    height = float(np.clip(h0 + (stature - s0) * (h1 - h0) / (s1 - s0), 0.0, 1.0))
    final = phenotype.astype(np.float64).copy()
    final[_HEIGHT] = height
    return height, float(measure_stature(body, final[None])[0])


# ------------------------------------------------------------------ skin
#: skin tones from very light to very dark, sRGB in [0, 1]
SKIN_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.98, 0.87, 0.77),
    (0.93, 0.76, 0.63),
    (0.84, 0.63, 0.48),
    (0.71, 0.50, 0.35),
    (0.55, 0.36, 0.24),
    (0.38, 0.24, 0.16),
    (0.24, 0.15, 0.11),
)
#: multiplicative brightness noise and per-channel noise (standard deviations)
_SKIN_BRIGHTNESS_SD = 0.04
_SKIN_CHANNEL_SD = 0.015


def skin_colour(tone: float) -> np.ndarray:
    """(3,) sRGB of ``tone`` in [0, 1] (0 very light, 1 very dark) along
    :data:`SKIN_PALETTE`, interpolated in linear RGB."""
    palette = srgb_to_linear(np.asarray(SKIN_PALETTE))
    x = float(np.clip(tone, 0.0, 1.0)) * (len(palette) - 1)
    i = min(int(x), len(palette) - 2)
    t = x - i
    return linear_to_srgb((1 - t) * palette[i] + t * palette[i + 1])


# ------------------------------------------------------------------ hair
HAIR_STYLES: tuple[str, ...] = ("bald", "short_cap", "medium", "long", "ponytail")
#: style -> (length range, thickness range), metres. Length: how far hair reaches from the
#: scalp (for a ponytail, the tail); thickness: how far the hair volume stands off it.
_HAIR_SIZE_M: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "bald": ((0.0, 0.0), (0.0, 0.0)),
    "short_cap": ((0.01, 0.06), (0.005, 0.02)),
    "medium": ((0.08, 0.20), (0.01, 0.03)),
    "long": ((0.25, 0.50), (0.015, 0.04)),
    "ponytail": ((0.15, 0.40), (0.008, 0.02)),
}
#: style probabilities, in :data:`HAIR_STYLES` order, for men and women
_HAIR_STYLE_P = {"male": (0.08, 0.66, 0.2, 0.05, 0.01),
                 "female": (0.0, 0.12, 0.3, 0.38, 0.2)}
#: extra probability of a bald man at age 1 (linear from 0 at the adult age)
_OLD_BALD_P = 0.25
#: natural hair colours, sRGB in [0, 1]
_HAIR_COLOURS: dict[str, tuple[float, float, float]] = {
    "black": (0.04, 0.035, 0.03), "dark_brown": (0.17, 0.11, 0.07),
    "brown": (0.33, 0.21, 0.13), "light_brown": (0.52, 0.37, 0.24),
    "blond": (0.80, 0.66, 0.44), "auburn": (0.52, 0.22, 0.11),
    "grey": (0.58, 0.57, 0.55), "white": (0.87, 0.86, 0.83),
}
_DARK_HAIR = ("black", "dark_brown")
_NATURAL_HAIR_P = {"black": 0.25, "dark_brown": 0.3, "brown": 0.2, "light_brown": 0.1,
                   "blond": 0.1, "auburn": 0.05}
#: skin tones darker than this mostly have black or dark brown hair
_DARK_SKIN_TONE = 0.55
_DARK_SKIN_DARK_HAIR_P = 0.9
#: probability of grey or white hair: 0 up to _GREYING_AGE, then linear to 0.9 at age 1
_GREYING_AGE = 0.8
_OLD_GREY_P = 0.9
_HAIR_COLOUR_SD = 0.02


@dataclasses.dataclass(frozen=True)
class HairSpec:
    """Parameters of a hair volume for a later geometry step.

    Attributes:
        style: one of :data:`HAIR_STYLES`.
        length_m: how far the hair reaches from the scalp, metres (a ponytail: its tail).
        thickness_m: how far the hair volume stands off the scalp, metres.
        rgb: (3,) sRGB colour in [0, 1].
    """

    style: str
    length_m: float
    thickness_m: float
    rgb: tuple[float, float, float]

    def as_dict(self) -> dict[str, object]:
        return {"style": self.style, "length_m": self.length_m,
                "thickness_m": self.thickness_m, "rgb": list(self.rgb)}

    @classmethod
    def from_dict(cls, d: dict) -> HairSpec:
        return cls(style=str(d["style"]), length_m=float(d["length_m"]),
                   thickness_m=float(d["thickness_m"]),
                   rgb=tuple(float(c) for c in d["rgb"]))


@dataclasses.dataclass(eq=False)
class SubjectSample:
    """One synthetic subject.

    Attributes:
        phenotype: (6,) float32 anny phenotypes in [0, 1], :data:`PHENOTYPE_NAMES` order.
        skin_rgb: (3,) float32 sRGB skin albedo in [0, 1].
        hair: the hair parameters.
        stature_m: the subject's stature, metres (measured on the body when the sampler
            had it, else from the :func:`stature_m` table).
    """

    phenotype: np.ndarray
    skin_rgb: np.ndarray
    hair: HairSpec
    stature_m: float

    def as_dict(self) -> dict[str, object]:
        """Plain values for a JSON manifest."""
        return {"phenotype": dict(zip(PHENOTYPE_NAMES, self.phenotype.tolist(), strict=True)),
                "skin_rgb": self.skin_rgb.tolist(), "hair": self.hair.as_dict(),
                "stature_m": self.stature_m}

    @classmethod
    def from_dict(cls, d: dict) -> SubjectSample:
        """Inverse of :meth:`as_dict`."""
        return cls(phenotype=np.array([d["phenotype"][n] for n in PHENOTYPE_NAMES],
                                      dtype=np.float32),
                   skin_rgb=np.asarray(d["skin_rgb"], dtype=np.float32),
                   hair=HairSpec.from_dict(d["hair"]), stature_m=float(d["stature_m"]))


def _sample_gender(rng: np.random.Generator) -> float:
    if rng.random() < _ANDROGYNOUS_PROBABILITY:
        return float(rng.uniform(0.3, 0.7))
    centre = float(rng.integers(0, 2))
    return float(np.clip(centre + rng.normal(0.0, _GENDER_SD), 0.0, 1.0))


def _sample_age(rng: np.random.Generator) -> float:
    weights = np.array([w for w, _, _ in _AGE_MIXTURE])
    _, lo, hi = _AGE_MIXTURE[rng.choice(len(_AGE_MIXTURE), p=weights / weights.sum())]
    return float(rng.uniform(lo, hi))


def _sample_stature(rng: np.random.Generator, gender: float, age: float) -> float:
    mean = (1 - gender) * _MEAN_STATURE_M["male"] + gender * _MEAN_STATURE_M["female"]
    lo, hi = ADULT_STATURE_RANGE_M
    adult = float(np.clip(rng.normal(mean, _STATURE_SD_M), lo, hi))
    growth = np.interp(age, [AGE_RANGE[0], _ADULT_AGE], [_TEEN_STATURE_FACTOR, 1.0])
    return adult * float(growth)


def _sample_hair(rng: np.random.Generator, gender: float, age: float,
                 skin_tone: float) -> HairSpec:
    key = "female" if gender >= 0.5 else "male"
    p = np.array(_HAIR_STYLE_P[key], dtype=np.float64)
    if key == "male":
        p[HAIR_STYLES.index("bald")] += _OLD_BALD_P * float(
            np.clip((age - _ADULT_AGE) / (1 - _ADULT_AGE), 0, 1))
    style = HAIR_STYLES[rng.choice(len(HAIR_STYLES), p=p / p.sum())]
    (l_lo, l_hi), (t_lo, t_hi) = _HAIR_SIZE_M[style]
    grey_p = _OLD_GREY_P * float(np.clip((age - _GREYING_AGE) / (1 - _GREYING_AGE), 0, 1))
    if rng.random() < grey_p:
        name = "grey" if rng.random() < 0.6 else "white"
    elif skin_tone > _DARK_SKIN_TONE and rng.random() < _DARK_SKIN_DARK_HAIR_P:
        name = _DARK_HAIR[rng.integers(len(_DARK_HAIR))]
    else:
        names = list(_NATURAL_HAIR_P)
        weights = np.array([_NATURAL_HAIR_P[n] for n in names])
        name = names[rng.choice(len(names), p=weights / weights.sum())]
    rgb = np.clip(np.asarray(_HAIR_COLOURS[name]) + rng.normal(0, _HAIR_COLOUR_SD, 3), 0, 1)
    return HairSpec(style=style, length_m=float(rng.uniform(l_lo, l_hi)),
                    thickness_m=float(rng.uniform(t_lo, t_hi)),
                    rgb=tuple(float(c) for c in rgb))


def sample_subject(rng: np.random.Generator, body: BodyModel | None = None) -> SubjectSample:
    """Draw one subject: phenotype, skin tone and hair (see the module docstring).

    Args:
        body: the anny body; when given, the height phenotype is corrected so that the
            measured stature is the drawn one (the draws from ``rng`` are the same).
    """
    gender = _sample_gender(rng)
    age = _sample_age(rng)
    stature = _sample_stature(rng, gender, age)
    phenotype = np.empty(len(PHENOTYPE_NAMES), dtype=np.float32)
    phenotype[_GENDER], phenotype[_AGE] = gender, age
    phenotype[_MUSCLE] = rng.beta(*_MUSCLE_BETA)
    phenotype[_WEIGHT] = rng.beta(*_WEIGHT_BETA)
    phenotype[_HEIGHT] = height_for_stature(gender, age, stature)
    phenotype[_PROPORTIONS] = rng.beta(*_PROPORTIONS_BETA)
    tone = float(rng.uniform())
    skin = skin_colour(tone) * (1 + rng.normal(0, _SKIN_BRIGHTNESS_SD))
    skin = np.clip(skin + rng.normal(0, _SKIN_CHANNEL_SD, 3), 0, 1).astype(np.float32)
    hair = _sample_hair(rng, gender, age, tone)
    if body is None:
        measured = stature_m(gender, age, float(phenotype[_HEIGHT]))
    else:
        phenotype[_HEIGHT], measured = _calibrate_height(body, phenotype, stature)
    return SubjectSample(phenotype=phenotype, skin_rgb=skin, hair=hair, stature_m=measured)


def sample_split_subject(split: str, index: int, seed: int = 0,
                         body: BodyModel | None = None) -> SubjectSample:
    """Subject ``index`` of ``split`` (one of :data:`SPLITS`), from its own seed stream
    :func:`~icon.synth.splits.split_kind_rng` ("subject", split, index, seed). Deterministic
    (for a given ``body``, see :func:`sample_subject`)."""
    return sample_subject(split_kind_rng("subject", split, index, seed), body=body)
