# Helpers shared by the rules: config validation, subject discovery, wildcard
# constraints, input functions and the final targets. Functions only, no rules.
import json
import math
import sys
from functools import cache
from pathlib import Path

from icon.config import ConfigError, validate_config
from icon.io import check_checkpoint, check_writable
from icon.hps.observe import STAGE_KEYS
from icon.stages.frames import FRAME_PATTERN
from icon.stages.hps import PACKAGED_LIFTER, check_params_dir
from icon.stages.inputs import SUBJECT_PATTERN, discover_subjects
from icon.stages.reconstruct import PACKAGED_IMPLICIT
from icon.stages.refine import PACKAGED_NORMALS, PACKAGED_NORMALS_NOPRIOR
from icon.stages.runlock import clear_stale_locks, lock_files, record_owner

# Validate at start-up and fill the schema's defaults (in place: rules read `config`).
config.update(
    validate_config(
        config, schema_path=workflow.source_path("../schemas/config.schema.yaml")
    )
)

# A read-only or unwritable working directory stops the run before any job.
check_writable("results", "the results folder")

# A run killed earlier on this machine left its lock: remove it (icon.stages.runlock), so
# that running the same command again resumes. LOCKS_AT_START: the locks before this run's
# own, for the onstart handler (Snakefile) that records this run as their owner.
for message in clear_stale_locks():
    print(f"icon: {message}", file=sys.stderr)
LOCKS_AT_START = lock_files()


@cache
def subjects():
    """name -> Subject found in config["input_dir"] (looked up once, when the DAG is
    built, so that linting works without inputs; a missing or empty input folder fails
    the run with icon.stages.inputs.InputError)."""
    return discover_subjects(config["input_dir"])


wildcard_constraints:
    subject=SUBJECT_PATTERN,
    motion=SUBJECT_PATTERN,
    frame=FRAME_PATTERN,
    split="train|val|test-fp|test-nfp",
    shard=r"\d{4}",


def subject_source(wildcards):
    """The video file, image folder or image of a subject (input of rule frames)."""
    try:
        return str(subjects()[wildcards.subject].path)
    except KeyError:
        known = ", ".join(subjects())
        raise ValueError(
            f"unknown subject {wildcards.subject!r} (subjects in "
            f"{config['input_dir']}: {known})"
        ) from None


def subject_frames(subject):
    """How many frames a subject's jobs will process: 1 for a single image; else the
    fitted (or decoded) frames once known, before that ``frames.max_frames`` (or 1,000
    without a limit). Sizes the jobs' time limits (:func:`job_minutes`)."""
    if subjects()[subject].kind == "image":
        return 1
    for index, key in (("fit/index.json", "n_fitted"), ("frames/frames.json", "frames")):
        path = Path("results") / subject / index
        if path.is_file():
            value = json.loads(path.read_text()).get(key)
            return value if isinstance(value, int) else len(value or [])
    return config["frames"]["max_frames"] or 1000


def mesh_threads(wildcards):
    """Threads of a subject's meshes job: 1 for a single image, else 2 (worker processes
    that share the frames; Snakemake lowers it to --cores)."""
    return 1 if subject_frames(wildcards.subject) == 1 else 2


#: a job's minutes: fixed, and per frame (about twice what one core of the machines
#: measured takes: python -m icon.bench throughput); multiplied by the attempt
JOB_MINUTES = {"observe": (3, 0.2), "meshes": (3, 0.5), "animate": (2, 0.2)}


def job_minutes(subject, job, attempt):
    """The time limit (minutes) of ``job`` ("observe", "meshes" or "animate") for
    ``subject`` on its ``attempt``-th try (a retried job gets more time)."""
    fixed, per_frame = JOB_MINUTES[job]
    return math.ceil((fixed + per_frame * subject_frames(subject)) * attempt)


def animate_minutes(wildcards, attempt):
    """The time limit of an animate job: by the frames of the motion's subject."""
    return job_minutes(wildcards.motion, "animate", attempt)


# The fit settings of config["hps"] (the fields of icon.hps.fit.FitSettings).


def fit_settings():
    """config["hps"] without the keys that are not fit settings (a plain dict)."""
    return {k: v for k, v in config["hps"].items() if k not in STAGE_KEYS}


def user_params_dir(wildcards):
    """``{hps.params_dir}/{subject}`` if the user gave parameters for this subject, else
    None. A params_dir that does not exist, or a parameter file with wrong keys, stops the
    run before any job (icon.stages.hps.check_params_dir), so that no fit is redone and
    lost over a bad file."""
    root = config["hps"]["params_dir"]
    if root is None:
        return None
    if not Path(root).is_dir():
        raise ConfigError(f"config key 'hps.params_dir' = {root!r}: no such folder")
    return _checked_params_dir(str(Path(root) / wildcards.subject))


@cache
def _checked_params_dir(subject_dir):
    if not Path(subject_dir).is_dir():
        return None
    check_params_dir(subject_dir)
    return subject_dir


@cache
def _weights_file(key, packaged):
    """The checkpoint of config key ``key`` (dotted): its value, or the packaged file where
    it is null. A truncated or foreign file stops the run before any job
    (icon.io.check_checkpoint); one that does not exist yet is left to Snakemake (a rule
    such as train_implicit may make it, else it is a missing input)."""
    section, name = key.split(".")
    value = config[section][name]
    path = Path(value) if value is not None else Path(packaged)
    if not path.exists():
        return str(path)
    return str(check_checkpoint(path, f"config key {key!r}"))


def lifter_checkpoint():
    """The landmark lifter's weights (input `lifter` of fit_body): none when ``hps.lifter``
    is null, the packaged file when it is "packaged", else the configured path."""
    if config["hps"]["lifter"] is None:
        return []
    if config["hps"]["lifter"] == "packaged":
        return str(check_checkpoint(PACKAGED_LIFTER, "config key 'hps.lifter'"))
    return _weights_file("hps.lifter", PACKAGED_LIFTER)


def normals_checkpoint():
    """The normal networks' weights (input `normals` of refine): ``normals.checkpoint``, or
    the packaged ones (icon/normals/weights/normals.pt) when it is null. A file that does
    not exist stops the run as a missing input."""
    return _weights_file("normals.checkpoint", PACKAGED_NORMALS)


def loop_normals_checkpoint():
    """The networks that give the refinement loop its targets (input `loop_normals` of
    refine): the image-only pair (``normals.noprior_checkpoint``, or the packaged one when
    null) when ``refine.loop_normals`` is noprior, otherwise the same file as
    :func:`normals_checkpoint`."""
    if config["refine"]["loop_normals"] == "noprior":
        return _weights_file("normals.noprior_checkpoint", PACKAGED_NORMALS_NOPRIOR)
    return normals_checkpoint()


def implicit_checkpoint():
    """The implicit function's weights (input `implicit` of reconstruct):
    ``reconstruct.checkpoint``, or the packaged one when it is null."""
    return _weights_file("reconstruct.checkpoint", PACKAGED_IMPLICIT)


def reconstruct_settings():
    """config["reconstruct"] without ``checkpoint`` (an input file, not a setting):
    the fields of icon.stages.reconstruct.ReconstructSettings."""
    return {k: v for k, v in config["reconstruct"].items() if k != "checkpoint"}


def avatar_subjects():
    """Names of the subjects whose avatar is part of the default target
    (``avatar.subjects``: videos, all, none or a list of names)."""
    choice = config["avatar"]["subjects"]
    found = subjects()
    if choice == "none":
        return []
    if choice == "all":
        return list(found)
    if choice == "videos":
        return [name for name, s in found.items() if s.kind == "video"]
    unknown = [name for name in choice if name not in found]
    if unknown:
        raise ValueError(f"config key 'avatar.subjects' names unknown subjects {unknown} "
                         f"(subjects in {config['input_dir']}: {', '.join(found)})")
    return list(choice)


def all_targets(wildcards):
    """Final products of every subject (extended as later stages are added)."""
    return expand(
        [
            "results/{subject}/segment_sheet.png",
            "results/{subject}/fit_sheet.png",
            "results/{subject}/mesh_sheet.png",
        ],
        subject=subjects(),
    ) + expand("results/{subject}/avatar/avatar.glb", subject=avatar_subjects())


def _synth_shard_ids(split):
    return [f"{i:04d}" for i in range(config["synth"]["shards"][split])]


def synth_shard_files(wildcards):
    """Every shard of ``wildcards.split`` (input of synth_manifest)."""
    return expand(
        "results/synth/{split}/shard_{shard}.zip",
        split=wildcards.split,
        shard=_synth_shard_ids(wildcards.split),
    )


def synth_sheet_files(wildcards):
    """The contact sheet of every shard of ``wildcards.split``."""
    return expand(
        "results/synth/{split}/shard_{shard}.png",
        split=wildcards.split,
        shard=_synth_shard_ids(wildcards.split),
    )


def synth_targets(wildcards):
    """The manifest of every split with at least one shard (target `synth`)."""
    splits = [s for s, n in config["synth"]["shards"].items() if n > 0]
    return expand("results/synth/{split}/manifest.json", split=splits)


def synth_split_shards(split):
    """All shard files of a synth split, as configured (input of the training rules)."""
    return expand("results/synth/{split}/shard_{shard}.zip", split=split,
                  shard=_synth_shard_ids(split))


#: the option of each training section that makes it read the fitted bodies
FITTED_OPTIONS = {"train_normals": "fitted_prob", "train_implicit": "fitted_fraction"}


def fitted_split_files(split, section="train_normals"):
    """The fitted bodies of every shard of a split when the training ``section`` uses them
    (its FITTED_OPTIONS option > 0), else []."""
    if config[section].get(FITTED_OPTIONS[section], 0) <= 0:
        return []
    return expand("results/synth/{split}/fitted_{shard}.npz", split=split,
                  shard=_synth_shard_ids(split))
