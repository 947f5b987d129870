"""The Snakemake workflow end to end: lint, dry run, and a tiny real run."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from icon.bench.robust import TINY_AVATAR
from icon.io import read_image, read_json, write_image

pytestmark = pytest.mark.workflow

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE_TIMEOUT_S = 300
N_VIDEO_FRAMES = 4
MAX_FRAMES = 3




def snakemake(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run the repository's workflow with its default profile (2 cores, keep-going)."""
    command = [sys.executable, "-m", "snakemake", "--snakefile", REPO / "Snakefile",
               "--workflow-profile", REPO / "profiles" / "default", *args]
    return subprocess.run([str(c) for c in command], cwd=REPO, capture_output=True,
                          text=True, timeout=SNAKEMAKE_TIMEOUT_S, check=False)


def write_video(path: Path, n_frames: int) -> Path:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    for i in range(n_frames):
        writer.write(np.full((48, 64, 3), 30 * i, np.uint8))
    writer.release()
    return path


def workdir_with_config(tmp_path: Path, **overrides) -> tuple[Path, Path]:
    """A working directory, and a config file whose input_dir is ``tmp_path/input``."""
    (tmp_path / "input").mkdir(exist_ok=True)
    workdir = tmp_path / "work"
    workdir.mkdir()
    cfg = {"input_dir": str(tmp_path / "input"), "frames": {"max_frames": MAX_FRAMES},
           "segment": {"size": 64}, "hps": {"iterations": 10, "silhouette_size": 32},
           "refine": {"iterations": 4, "size": 64, "snapshot_every": 2},
           "reconstruct": {"resolution": 64}, "avatar": TINY_AVATAR, **overrides}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    return workdir, config


def job_counts(output: str) -> dict[str, int]:
    """The "Job stats" table of a snakemake run: rule -> number of jobs."""
    table = output.split("Job stats:")[1].split("\n\n")[0]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.MULTILINE)}


def test_lint_is_clean() -> None:
    result = snakemake("--lint")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Congratulations" in result.stdout + result.stderr


def test_dry_run_lists_two_jobs_per_subject(tmp_path: Path) -> None:
    workdir, config = workdir_with_config(tmp_path)
    write_video(tmp_path / "input" / "walk.mp4", N_VIDEO_FRAMES)
    write_image(tmp_path / "input" / "seq" / "0.png", np.zeros((8, 8, 3), np.uint8))
    write_image(tmp_path / "input" / "still.jpg", np.zeros((8, 8, 3), np.uint8))
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert job_counts(output) == {"observe": 3, "meshes": 3, "avatar": 1, "all": 1,
                                  "total": 8}
    for subject in ("walk", "seq", "still"):
        assert f"results/{subject}/segment_sheet.png" in output
        assert f"results/{subject}/fit_sheet.png" in output
        assert f"results/{subject}/mesh_sheet.png" in output
    # an avatar for the video only (avatar.subjects: videos), or for the named subjects
    assert "results/walk/avatar/avatar.glb" in output
    assert "results/seq/avatar" not in output and "results/still/avatar" not in output
    cfg = yaml.safe_load(config.read_text())
    cfg["avatar"]["subjects"] = ["seq"]
    config.write_text(yaml.safe_dump(cfg))
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "results/seq/avatar/avatar.glb" in output and "results/walk/avatar" not in output
    cfg["avatar"]["subjects"] = ["nobody"]
    config.write_text(yaml.safe_dump(cfg))
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    assert result.returncode != 0
    assert "'avatar.subjects' names unknown subjects ['nobody']" in result.stdout + result.stderr


def test_animate_target_drives_one_subject_by_another(tmp_path: Path) -> None:
    """results/{subject}/animated/{motion}/motion.mp4: on demand, one job after the
    avatar of the one subject and the refined bodies of the other."""
    workdir, config = workdir_with_config(tmp_path, animate={"resolution": 64})
    write_video(tmp_path / "input" / "walk.mp4", N_VIDEO_FRAMES)
    write_video(tmp_path / "input" / "jump.mp4", N_VIDEO_FRAMES)
    result = snakemake("-n", "--directory", workdir, "--configfile", config, "--",
                       "results/walk/animated/jump/motion.mp4",
                       "results/walk/animated/jump/motion.glb")
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert job_counts(output) == {"observe": 2, "meshes": 2, "avatar": 1, "animate": 1,
                                  "total": 6}
    assert "results/walk/avatar/avatar.pt" in output and "results/jump/refine" in output
    assert "benchmarks/animate/walk/jump.tsv" in output
    assert "results/jump/avatar" not in output  # the motion's subject needs no avatar


def test_config_errors_stop_the_run_naming_the_key(tmp_path: Path) -> None:
    workdir, config = workdir_with_config(tmp_path, frames={"strid": 2})
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    assert result.returncode != 0
    assert "config key 'frames.strid' is not allowed" in result.stdout + result.stderr


def test_the_landmark_lifter_is_an_input_of_the_fit(tmp_path: Path) -> None:
    workdir, config = workdir_with_config(tmp_path, hps={"lifter": "nowhere/lifter.pt"})
    write_image(tmp_path / "input" / "still.jpg", np.zeros((8, 8, 3), np.uint8))
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    assert result.returncode != 0
    assert "nowhere/lifter.pt" in result.stdout + result.stderr  # a missing input, named
    cfg = yaml.safe_load(config.read_text())
    cfg["hps"]["lifter"] = None  # MediaPipe's world landmarks: no lifter file needed
    config.write_text(yaml.safe_dump(cfg))
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    assert result.returncode == 0, result.stdout + result.stderr


def test_bad_checkpoints_and_params_files_stop_the_run_before_any_job(tmp_path: Path) -> None:
    """Refused when the DAG is built, so that no finished output is redone and lost."""
    packaged = REPO / "icon" / "normals" / "weights" / "normals.pt"
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(packaged.read_bytes()[:100_000])
    params = tmp_path / "params" / "still"
    params.mkdir(parents=True)
    (params / "000000.json").write_text('{"betas": [0, 0]}')
    for name, overrides, message in (
            ("normals", {"normals": {"checkpoint": str(truncated)}},
             f"config key 'normals.checkpoint': {truncated} is not a whole checkpoint"),
            ("implicit", {"reconstruct": {"checkpoint": str(truncated)}},
             f"config key 'reconstruct.checkpoint': {truncated} is not a whole checkpoint"),
            ("params", {"hps": {"params_dir": str(tmp_path / "params")}},
             f"{params / '000000.json'}: missing key 'shape'")):
        where = tmp_path / f"run_{name}"
        where.mkdir()
        workdir, config = workdir_with_config(where, **overrides)
        write_image(where / "input" / "still.jpg", np.zeros((8, 8, 3), np.uint8))
        result = snakemake("-n", "--directory", workdir, "--configfile", config)
        assert result.returncode != 0
        assert message in result.stdout + result.stderr, result.stdout + result.stderr


def test_fitted_bodies_are_inputs_of_the_trainings_only_when_used(tmp_path: Path) -> None:
    synth = {"shards": {"train": 2, "val": 1, "test-fp": 0, "test-nfp": 0}}
    for target, option in (("train_normals", "fitted_prob"),
                           ("train_implicit", "fitted_fraction")):
        for prob, expected in ((0.0, None), (0.5, 3)):  # one per train and val shard
            where = tmp_path / f"{target}_{prob}"
            where.mkdir()
            workdir, config = workdir_with_config(where, synth=synth, **{target: {option: prob}})
            result = snakemake("-n", target, "--directory", workdir, "--configfile", config)
            assert result.returncode == 0, result.stdout + result.stderr
            assert job_counts(result.stdout).get("fitted_bodies") == expected, (target, prob)


def test_the_evaluation_waits_for_a_training_it_names(tmp_path: Path) -> None:
    synth = {"shards": {"train": 1, "val": 1, "test-fp": 0, "test-nfp": 0}}
    workdir, config = workdir_with_config(
        tmp_path, synth=synth, evaluate={"implicit": "results/train/implicit/implicit.pt"})
    result = snakemake("-n", "evaluate", "--directory", workdir, "--configfile", config)
    assert result.returncode == 0, result.stdout + result.stderr
    jobs = job_counts(result.stdout)
    assert jobs.get("train_implicit") == 1 and jobs.get("evaluate") == 1, jobs


def test_missing_input_folder_is_a_clear_error(tmp_path: Path) -> None:
    workdir, config = workdir_with_config(tmp_path, input_dir=str(tmp_path / "nope"))
    result = snakemake("-n", "--directory", workdir, "--configfile", config)
    assert result.returncode != 0
    assert f"input folder {tmp_path / 'nope'} does not exist" in result.stdout + result.stderr


def test_tiny_run_keeps_going_past_a_corrupt_video(tmp_path: Path) -> None:
    workdir, config = workdir_with_config(tmp_path)
    write_video(tmp_path / "input" / "good.mp4", N_VIDEO_FRAMES)
    bad = tmp_path / "input" / "bad.mp4"
    bad.write_bytes(b"not a video\n" * 100)
    result = snakemake("--directory", workdir, "--configfile", config)
    output = result.stdout + result.stderr
    assert result.returncode != 0, output  # one subject failed ...

    # ... but the good one went all the way through
    frames = read_json(workdir / "results/good/frames/frames.json")["frames"]
    assert [f["frame"] for f in frames] == ["000000", "000001", "000002"]
    index = read_json(workdir / "results/good/segment/index.json")
    assert index["n_frames"] == MAX_FRAMES and index["all_skipped"]  # gray frames: no person
    assert (workdir / "logs/observe/good.log").is_file()
    assert (workdir / "benchmarks/observe/good.tsv").is_file()
    # nobody to fit: the crops and their sheet stay, the meshes job says why
    assert (workdir / "results/good/segment_sheet.png").is_file()
    assert read_json(workdir / "results/good/fit/index.json")["fitted"] == []
    assert not (workdir / "results/good/mesh_sheet.png").exists()
    log = (workdir / "logs/meshes/good.log").read_text()
    assert "no frame to fit: the segment stage kept no frame" in log
    assert "segment_sheet.png" in log

    # the failed job left no output, and its log names the file and the fix
    assert not (workdir / "results/bad/frames").exists()
    log = (workdir / "logs/observe/bad.log").read_text()
    assert f"{bad}: OpenCV cannot open this video" in log and "re-encode it" in log


#: a caption of each kind of picture in the report (workflow/report/*.rst)
REPORT_CAPTIONS = ("square person crop", "fitted body's normals over each crop",
                   "before and after the loop", "four views at 0, 90, 180 and 270 degrees",
                   "driven by a motion")


def check_report(workdir: Path, config: Path, html: Path) -> None:
    """``snakemake --report`` of a finished run: one HTML file with the pictures of every
    stage and their captions; rendered by headless Chromium where it is installed (CI),
    a page that is not blank."""
    result = snakemake("--report", html, "--directory", workdir, "--configfile", config)
    assert result.returncode == 0, result.stdout + result.stderr
    added = re.findall(r"Adding (\S+) \(", result.stdout + result.stderr)
    for name in ("segment_sheet.png", "fit_sheet.png", "loss.png", "normal_front.png",
                 "turntable.png", "mesh_sheet.png", "motion.gif", "canonical_turntable.png"):
        assert name in added, (name, added)
    text = html.read_text()
    for caption in REPORT_CAPTIONS:
        assert caption in text, caption
    assert text.count("base64") >= len(added)  # the pictures are inside the file
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("check_report: no chromium on PATH, the page was not rendered")
        return
    shot = html.with_suffix(".png")
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu",
                    "--hide-scrollbars", "--window-size=1280,1600",
                    "--virtual-time-budget=10000", f"--screenshot={shot}", html.as_uri()],
                   capture_output=True, timeout=120, check=False)
    page = read_image(shot)
    assert page.shape[:2] == (1600, 1280)
    assert page.std() > 10 and len(np.unique(page.reshape(-1, 3), axis=0)) > 50, \
        "the report renders blank"


def test_tiny_demo_run_end_to_end(tmp_path: Path) -> None:
    """The demo input (an anny body rendered by the project) through the whole workflow."""
    from icon.stages.demo import make_demo_video

    workdir, config = workdir_with_config(tmp_path)
    make_demo_video(tmp_path / "input" / "demo.mp4", n_frames=3, size=256, resolution=128)
    result = snakemake("--directory", workdir, "--configfile", config)
    assert result.returncode == 0, result.stdout + result.stderr
    index = read_json(workdir / "results/demo/segment/index.json")
    assert index["kept"] == ["000000", "000001", "000002"], index
    crop = read_image(workdir / "results/demo/segment/000000.png", keep_alpha=True)
    assert crop.shape == (64, 64, 4)  # segment.size in this test's config
    alpha = crop[..., 3] > 0
    assert 0.1 < alpha.mean() < 0.6  # a person, centred with a margin
    rows, cols = np.nonzero(alpha)
    assert abs((rows.min() + rows.max()) / 2 - 32) < 4
    assert abs((cols.min() + cols.max()) / 2 - 32) < 6
    assert (workdir / "results/demo/segment_sheet.png").is_file()
    fit = read_json(workdir / "results/demo/fit/index.json")
    assert fit["fitted"] == index["kept"] and fit["video"] is True, fit
    assert fit["settings"]["iterations"] == 10  # the config reached the fit
    for frame in fit["fitted"]:
        for suffix in (".npz", ".json", ".ply", "_overlay.png"):
            assert (workdir / f"results/demo/fit/{frame}{suffix}").is_file()
    assert (workdir / "results/demo/fit_sheet.png").is_file()
    # the packaged networks: refined bodies, clothed meshes, colours, the sheet
    for frame in fit["fitted"]:
        refine = read_json(workdir / f"results/demo/refine/{frame}/refine.json")
        assert refine["iterations"] >= 1
        assert refine["normals_checkpoint"].endswith("icon/normals/weights/normals.pt")
        clean = read_json(workdir / f"results/demo/mesh/{frame}/clean.json")
        assert clean["watertight"], clean
        assert (workdir / f"results/demo/coloured/{frame}/turntable.png").is_file()
    assert (workdir / "results/demo/mesh_sheet.png").is_file()
    # the avatar of the video: every output, a GLB that reads back, the frames it used
    from icon.stages.avatar import AVATAR_FILES, TEXTURE_FILES

    for name in AVATAR_FILES + TEXTURE_FILES:
        assert (workdir / f"results/demo/avatar/{name}").is_file(), name
    record = read_json(workdir / "results/demo/avatar/avatar.json")
    assert record["frames"] == fit["fitted"] and record["motion"]["frames"] == 4
    from icon.avatar.export import read_rigged_glb, validate_glb

    validate_glb(workdir / "results/demo/avatar/avatar.glb")
    glb = read_rigged_glb(workdir / "results/demo/avatar/avatar.glb")
    # textured (TINY_AVATAR: 64 texels): UVs and an image, no vertex colours
    assert glb["colours"] is None and glb["texture"].shape == (64, 64, 3)
    assert len(glb["vertices"]) == record["texture"]["atlas_vertices"]
    assert (workdir / "results/demo/avatar_train/checkpoint.pt").is_file()
    # nothing to do on a second run
    again = snakemake("-n", "--directory", workdir, "--configfile", config)
    assert "Nothing to be done" in again.stdout + again.stderr
    check_report(workdir, config, tmp_path / "report.html")
    # the same input and config elsewhere: every output the same (JSON reports but for their
    # wall-clock seconds), frames, meshes, GLB and avatar byte for byte
    from icon.bench.robust import tree_hashes

    elsewhere = tmp_path / "again"
    elsewhere.mkdir()
    result = snakemake("--directory", elsewhere, "--configfile", config)
    assert result.returncode == 0, result.stdout + result.stderr
    first, second = tree_hashes(workdir / "results"), tree_hashes(elsewhere / "results")
    assert len(first) > 50 and sorted(first) == sorted(second)
    assert [k for k in first if first[k] != second[k]] == []


def test_tiny_synth_target(tmp_path: Path) -> None:
    """`snakemake synth` builds shards, their contact sheets and the split manifests."""
    synth = {"seed": 1, "shards": {"train": 1, "val": 0, "test-fp": 0, "test-nfp": 1},
             "subjects_per_shard": 1, "views": 2, "size": 64, "resolution": 64}
    workdir, config = workdir_with_config(tmp_path, synth=synth)
    result = snakemake("synth", "--directory", workdir, "--configfile", config)
    assert result.returncode == 0, result.stdout + result.stderr
    for split in ("train", "test-nfp"):
        manifest = read_json(workdir / f"results/synth/{split}/manifest.json")
        assert manifest["samples"] == 2 and manifest["seed"] == 1
        assert (workdir / f"results/synth/{split}/shard_0000.png").is_file()
    nfp = read_json(workdir / "results/synth/test-nfp/manifest.json")
    from icon.synth.poses import HELD_OUT_FAMILIES

    assert set(nfp["shards"][0]["pose_families"]) <= set(HELD_OUT_FAMILIES)
    assert not (workdir / "results/synth/val").exists()
