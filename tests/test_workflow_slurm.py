"""The tiny demo workflow through a real SLURM (`--profile profiles/slurm`): every output,
and proof that its jobs ran as SLURM jobs. CI starts a single-node SLURM first (.ci/slurm);
without one (no sbatch, or squeue cannot reach a controller) the test skips."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
import test_workflow
from test_workflow import REPO, workdir_with_config

from icon.io import read_json

pytestmark = [pytest.mark.workflow, pytest.mark.slurm]

# the whole run, submissions and status polls included (about 3 minutes on 2 CPU cores)
SLURM_TIMEOUT_S = 900
REMOTE_RULES = ("observe", "meshes", "avatar")  # one job each for the one subject
FRAMES = ["000000", "000001", "000002"]


def slurm_or_skip() -> None:
    if shutil.which("sbatch") is None:
        pytest.skip("SLURM is absent: no sbatch on PATH (.ci/slurm installs and starts a "
                    "single-node SLURM)")
    try:
        queue = subprocess.run(["squeue", "--noheader"], capture_output=True, text=True,
                               timeout=30, check=False)
    except (OSError, subprocess.TimeoutExpired) as error:
        pytest.skip(f"SLURM is absent: squeue failed ({error}); .ci/slurm starts one")
    if queue.returncode != 0:
        pytest.skip(f"SLURM is absent: squeue failed ({queue.stderr.strip()}); .ci/slurm "
                    "starts one")


def slurm_config() -> dict[str, str]:
    shown = subprocess.run(["scontrol", "show", "config"], capture_output=True, text=True,
                           timeout=30, check=True).stdout
    return {m[1]: m[2].strip() for m in re.finditer(r"^(\w+)\s*=(.*)$", shown, re.MULTILINE)}


def slurm_job_records(job_ids: set[str]) -> dict[str, dict[str, str]]:
    """What slurmctld recorded of these jobs: the job completion log where there is one
    (jobcomp/filetxt, .ci/slurm's set-up), else `scontrol show job` (kept MinJobAge)."""
    config = slurm_config()
    records: dict[str, dict[str, str]] = {}
    if config.get("JobCompType") == "jobcomp/filetxt":
        for line in Path(config["JobCompLoc"]).read_text().splitlines():
            fields = dict(re.findall(r"(\w+)=(\S*)", line))
            if fields.get("JobId") in job_ids:
                records[fields["JobId"]] = fields
    for job_id in job_ids - set(records):
        shown = subprocess.run(["scontrol", "show", "job", "--oneliner", job_id],
                               capture_output=True, text=True, timeout=30, check=False)
        fields = dict(re.findall(r"(\w+)=(\S*)", shown.stdout))
        if fields.get("JobId") == job_id:
            records[job_id] = fields
    return records


def cancel_jobs_in(workdir: Path) -> None:
    """A run killed by the timeout leaves its SLURM jobs behind: cancel them."""
    queue = subprocess.run(["squeue", "--noheader", "--format=%i|%Z"], capture_output=True,
                           text=True, timeout=30, check=False).stdout
    ids = [i for i, _, where in (line.partition("|") for line in queue.splitlines())
           if where.strip() == str(workdir)]
    if ids:
        subprocess.run(["scancel", *ids], timeout=30, check=False)


def test_tiny_demo_run_through_slurm(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    slurm_or_skip()
    from icon.stages.demo import make_demo_video

    workdir, config = workdir_with_config(tmp_path)
    make_demo_video(tmp_path / "input" / "demo.mp4", n_frames=3, size=256, resolution=128)
    monkeypatch.setattr(test_workflow, "SNAKEMAKE_TIMEOUT_S", SLURM_TIMEOUT_S)
    try:
        # the default partition (Default=YES); no account and squeue for the status, as on
        # a cluster without slurmdbd; the logs of successful jobs kept to be looked at
        result = test_workflow.snakemake(
            "--profile", REPO / "profiles" / "slurm", "--slurm-status-command", "squeue",
            "--slurm-no-account", "--slurm-keep-successful-logs",
            "--slurm-init-seconds-before-status-checks", "5",
            "--directory", workdir, "--configfile", config)
    finally:
        cancel_jobs_in(workdir)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output

    # every output of the tiny demo run
    index = read_json(workdir / "results/demo/segment/index.json")
    assert index["kept"] == FRAMES, index
    fit = read_json(workdir / "results/demo/fit/index.json")
    assert fit["fitted"] == FRAMES and fit["settings"]["iterations"] == 10, fit
    for frame in FRAMES:
        assert (workdir / f"results/demo/segment/{frame}.png").is_file()
        for suffix in (".npz", ".json", ".ply", "_overlay.png"):
            assert (workdir / f"results/demo/fit/{frame}{suffix}").is_file()
        assert read_json(workdir / f"results/demo/refine/{frame}/refine.json")["iterations"] >= 1
        assert read_json(workdir / f"results/demo/mesh/{frame}/clean.json")["watertight"]
        assert (workdir / f"results/demo/coloured/{frame}/turntable.png").is_file()
    for sheet in ("segment_sheet.png", "fit_sheet.png", "mesh_sheet.png"):
        assert (workdir / f"results/demo/{sheet}").is_file(), sheet
    from icon.avatar.export import validate_glb
    from icon.stages.avatar import AVATAR_FILES

    for name in AVATAR_FILES:
        assert (workdir / f"results/demo/avatar/{name}").is_file(), name
    validate_glb(workdir / "results/demo/avatar/avatar.glb")

    # the jobs ran as SLURM jobs: snakemake names the job ids it got from sbatch, slurmstepd
    # wrote each job's output to the plugin's log named by that id, and slurmctld recorded
    # each job, COMPLETED, run on a node in this working directory
    submitted = set(re.findall(r"submitted with SLURM jobid (\d+)", output))
    logs = {rule: sorted((workdir / f".snakemake/slurm_logs/rule_{rule}").rglob("*.log"))
            for rule in REMOTE_RULES}
    assert all(len(found) == 1 for found in logs.values()), logs
    logged = {found[0].stem for found in logs.values()}
    assert submitted == logged and len(logged) == len(REMOTE_RULES), (submitted, logs)
    for rule, (log,) in logs.items():
        assert f"rule {rule}:" in log.read_text(), log  # the job's own snakemake, in SLURM
    records = slurm_job_records(logged)
    assert set(records) == logged, (logged, records)
    for record in records.values():
        assert record["JobState"] == "COMPLETED", record
        assert record["WorkDir"] == str(workdir), record
        assert record["NodeList"] not in ("", "(null)", "None"), record
