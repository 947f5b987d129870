"""Stages refine, reconstruct, clean, colour and mesh_sheet (icon.stages.refine,
.reconstruct, .clean, .colour, .preview; their files: .per_frame), and their rules:
outputs, the no-loop variant, and incremental reruns of the workflow.

Small sizes throughout (64 px crops, a 32 px loop, 64^3 surface grids); the normal
networks are a seeded, untrained NormalPair saved to tmp_path, so nothing depends on a
trained checkpoint.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from icon.io import read_image, read_json, write_image, write_json
from icon.stages.clean import clean_frame
from icon.stages.colour import TURNTABLE_VIEWS, colour_frame, colour_settings
from icon.stages.per_frame import (
    BODY_MESH,
    CLEAN_FILES,
    CLEAN_RECORD,
    COLOUR_FILES,
    LOOP_GIF,
    LOSS_PNG,
    MESH_GLB,
    MESH_OBJ,
    MESH_OVERLAY,
    MESH_PLY,
    NORMAL_BACK,
    NORMAL_FRONT,
    REFINE_FILES,
    REFINE_OVERLAY,
    REFINE_RECORD,
    REFINED_BODY,
    TEXTURED_FILES,
    TEXTURED_GLB,
    TEXTURED_MTL,
    TEXTURED_OBJ,
    TEXTURED_PNG,
    TURNTABLE,
)
from icon.stages.preview import mesh_sheet
from icon.stages.reconstruct import PACKAGED_IMPLICIT, reconstruct_frame
from icon.stages.refine import PACKAGED_NORMALS, refine_frame

SIZE = 64  # crop side, pixels (a multiple of the networks' 32)
LOOP = 32  # refinement resolution
RESOLUTION = 64  # surface grid
REFINE = {"iterations": 3, "size": LOOP, "repredict_every": 1, "snapshot_every": 1,
          "patience": None}
UPPER, LOWER = (200, 40, 40), (40, 40, 200)  # the crop's colours above / below the waist


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def normals_checkpoint(tmp_path_factory) -> Path:
    """A seeded, untrained G_front / G_back pair in the packaged checkpoint format."""
    from icon.normals.model import NormalPair
    from icon.normals.train import TrainSettings, export_weights

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("normals") / "normals.pt"
    export_weights(NormalPair(use_body=True), path, TrainSettings(), 0, [])
    return path


@pytest.fixture(scope="module")
def flat_normals_checkpoint(tmp_path_factory) -> Path:
    """Networks that answer the flat normals of a cut-out, facing the camera (front) and
    away from it (back), whatever the input: a known predictor, under which the
    reconstruction always finds a surface (random weights' noise may give none)."""
    from icon.normals.model import SHUFFLE, NormalPair
    from icon.normals.train import TrainSettings, export_weights

    net = NormalPair(use_body=True)
    with torch.no_grad():
        for side, z in ((net.front, 1.0), (net.back, -1.0)):
            side.head.weight.zero_()
            side.head.bias.copy_(torch.tensor([0.0, 0.0, z]).repeat_interleave(SHUFFLE**2))
    path = tmp_path_factory.mktemp("flat") / "normals.pt"
    export_weights(net, path, TrainSettings(), 0, [])
    return path


@dataclasses.dataclass
class Frame:
    """One frame as the segment and fit_body stages leave it."""

    crop: Path  # RGBA crop
    fit: Path  # .npz with the fit's keys
    vertices: np.ndarray  # (V, 3) the fitted body, body frame, metres
    camera: object
    mask: np.ndarray  # (SIZE, SIZE) bool


def _fit_arrays(params, camera) -> dict[str, np.ndarray]:
    arrays = {k: v[0] for k, v in params.as_numpy().items()}
    arrays.update(camera_rotation=camera.rotation, camera_scale=np.float64(camera.scale),
                  camera_translation=camera.translation, image_size=np.int64(camera.image_size))
    return arrays


@pytest.fixture(scope="module")
def frame(body, tmp_path_factory) -> Frame:
    """The example body rendered shaded into a crop, red above the waist and blue below,
    with its parameters and camera saved as a fit output."""
    from icon.body.anny_body import example_params
    from icon.render.camera import OrthoCamera
    from icon.render.raycast import RayCaster, interpolate, shade

    root = tmp_path_factory.mktemp("frame")
    params = example_params(body)
    with torch.no_grad():
        vertices = body(params).vertices[0].double().numpy()
    faces = body.faces.numpy()
    camera = OrthoCamera.fit(vertices, image_size=SIZE, margin=0.1)
    maps = RayCaster(vertices, faces, SIZE).render("front", camera)
    waist = np.median(vertices[:, 2])
    colours = np.where((vertices[:, 2] > waist)[:, None], UPPER, LOWER) / 255.0
    rgb = shade(maps, interpolate(maps, faces, colours), ambient=1.0,
                background=(0.5, 0.5, 0.5))
    alpha = np.where(maps.mask, 255, 0).astype(np.uint8)
    write_image(root / "000000.png", np.dstack([rgb, alpha]))
    np.savez(root / "000000.npz", **_fit_arrays(params, camera))
    return Frame(root / "000000.png", root / "000000.npz", vertices, camera, maps.mask)


@pytest.fixture(scope="module")
def refined(body, frame, normals_checkpoint, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("refine") / "000000"
    record = refine_frame(frame.crop, frame.fit, out, REFINE, normals_checkpoint,
                          body=body)
    return out, record


@pytest.fixture(scope="module")
def oracle_refine_dir(body, frame, tmp_path_factory) -> Path:
    """A refine folder whose 'clothed' normals are the body's own: the reconstruction
    should then hug the body."""
    from icon.post.export import write_ply
    from icon.render.raycast import RayCaster

    root = tmp_path_factory.mktemp("oracle")
    front, back = RayCaster(frame.vertices, body.faces.numpy(), SIZE).render_pair(frame.camera)
    write_image(root / NORMAL_FRONT, front.normal_rgb())
    write_image(root / NORMAL_BACK, back.normal_rgb())
    with np.load(frame.fit) as npz:
        write_json(root / REFINED_BODY, {k: npz[k].tolist() for k in npz.files})
    write_ply(root / BODY_MESH, frame.vertices, body.faces.numpy())
    return root


@pytest.fixture(scope="module")
def raw(body, oracle_refine_dir, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("raw") / "000000.ply"
    stats = reconstruct_frame(oracle_refine_dir, out, {"resolution": RESOLUTION},
                              body=body)
    return out, stats


@pytest.fixture(scope="module")
def cleaned(raw, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("mesh") / "000000"
    return out, clean_frame(raw[0], out, {"fill_holes": 100})


@pytest.fixture(scope="module")
def coloured(body, cleaned, frame, oracle_refine_dir, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("coloured") / "000000"
    return out, colour_frame(cleaned[0], frame.crop, oracle_refine_dir, out, body=body)


def _dilate(mask: np.ndarray, px: int = 1) -> np.ndarray:
    import cv2

    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * px + 1,) * 2, np.uint8)) > 0


def _mesh(path: Path):
    import trimesh

    return trimesh.load(str(path), process=False, force="mesh")


# ---------------------------------------------------------------- refine


def test_packaged_checkpoint_paths_match_the_libraries() -> None:
    from icon.implicit.train import PACKAGED_CHECKPOINT
    from icon.normals.model import PACKAGED

    assert PACKAGED_NORMALS == PACKAGED["prior"].resolve()
    assert PACKAGED_IMPLICIT == PACKAGED_CHECKPOINT.resolve()


def test_refine_writes_every_output(refined) -> None:
    out, record = refined
    assert sorted(p.name for p in out.iterdir()) == sorted(REFINE_FILES)
    assert read_json(out / REFINE_RECORD)["history"] == record["history"]
    assert record["refined"] is True and record["iterations"] == 3
    assert record["predictor_calls"] == 3  # repredict_every 1
    assert [len(v) for v in record["history"].values()] == [3, 3, 3, 3]
    assert record["size"] == SIZE and record["loop_size"] == LOOP
    assert record["seconds"]["total"] >= record["seconds"]["loop"] > 0
    for name in (LOSS_PNG, REFINE_OVERLAY):
        assert read_image(out / name).ndim == 3
    assert read_image(out / REFINE_OVERLAY).shape == (LOOP, 2 * LOOP, 3)  # before|after


def test_refined_body_round_trips_and_matches_its_mesh(body, frame, refined) -> None:
    from icon.stages.hps import read_fit_params

    out, _ = refined
    params, camera = read_fit_params(out / REFINED_BODY, body)
    np.testing.assert_allclose(camera.rotation, frame.camera.rotation)
    assert camera.scale == pytest.approx(frame.camera.scale)
    np.testing.assert_allclose(camera.translation, frame.camera.translation)
    assert camera.image_size == SIZE
    with torch.no_grad():
        vertices = body(params).vertices[0].double().numpy()
    mesh = _mesh(out / BODY_MESH)
    np.testing.assert_allclose(mesh.vertices, vertices, atol=1e-5)  # float32 PLY
    np.testing.assert_array_equal(mesh.faces, body.faces.numpy())
    assert np.abs(vertices - frame.vertices).max() > 1e-4  # the loop moved the body


def test_final_normals_are_the_networks_on_the_refined_body(body, frame, refined,
                                                            normals_checkpoint) -> None:
    """The stored maps are the networks' prediction (mirror-averaged, the default) at the
    crop's resolution from the refined body's ray-cast maps, foreground = the person mask."""
    from icon.normals.predict import load_normals, predict_normals
    from icon.render.camera import decode_normals
    from icon.render.raycast import RayCaster

    out, _ = refined
    mesh = _mesh(out / BODY_MESH)
    front, back = RayCaster(np.asarray(mesh.vertices), body.faces.numpy(),
                            SIZE).render_pair(frame.camera)
    rgb = read_image(frame.crop)
    expected = predict_normals(load_normals(normals_checkpoint), rgb, frame.mask,
                               front.normal, back.normal, mirror=True)
    for name, want in zip((NORMAL_FRONT, NORMAL_BACK), expected, strict=True):
        got, mask = decode_normals(read_image(out / name))
        np.testing.assert_array_equal(mask, frame.mask)
        np.testing.assert_allclose(np.linalg.norm(got[mask], axis=-1), 1.0, atol=1e-5)
        # 8-bit encoding: one level is 1/127.5 per channel (plus renormalisation)
        assert np.abs(got[mask] - want[mask]).max() < 1.5 / 127.5 * 2


def test_loop_gif_has_one_frame_per_snapshot(refined) -> None:
    import imageio.v3 as iio

    out, _ = refined
    frames = iio.imread(out / LOOP_GIF, index=None)
    assert frames.shape == (3 + 1, LOOP, LOOP, 3)  # iterations 0, 1, 2 and the final body


def test_iterations_zero_keeps_the_fitted_body(body, frame, normals_checkpoint,
                                               tmp_path) -> None:
    from icon.stages.hps import read_fit_params

    record = refine_frame(frame.crop, frame.fit, tmp_path / "r",
                          {**REFINE, "iterations": 0}, normals_checkpoint, body=body)
    assert record["refined"] is False and record["iterations"] == 0
    assert record["settings"]["iterations"] == 0 and record["predictor_calls"] == 1
    assert len(record["history"]["total"]) == 1  # the fitted body's loss, for comparison
    fitted, _ = read_fit_params(frame.fit, body)
    kept, _ = read_fit_params(tmp_path / "r" / REFINED_BODY, body)
    for field in ("shape", "global_orient", "body_pose", "transl"):
        torch.testing.assert_close(getattr(kept, field), getattr(fitted, field))
    mesh = _mesh(tmp_path / "r" / BODY_MESH)
    np.testing.assert_allclose(mesh.vertices, frame.vertices, atol=1e-5)
    import imageio.v3 as iio

    assert len(iio.imread(tmp_path / "r" / LOOP_GIF, index=None)) == 1  # the fitted body


def test_refine_rejects_unknown_settings_and_bad_sizes(body, frame, normals_checkpoint,
                                                        tmp_path) -> None:
    with pytest.raises(ValueError, match="unknown refine setting"):
        refine_frame(frame.crop, frame.fit, tmp_path / "a", {"iteratons": 2},
                     normals_checkpoint, body=body)
    with pytest.raises(ValueError, match="multiple of 32"):
        refine_frame(frame.crop, frame.fit, tmp_path / "b", {**REFINE, "size": 48},
                     normals_checkpoint, body=body)
    with pytest.raises(ValueError, match="take the body's normals"):
        refine_frame(frame.crop, frame.fit, tmp_path / "c",
                     {**REFINE, "loop_normals": "noprior"}, normals_checkpoint,
                     loop_normals_checkpoint=normals_checkpoint, body=body)
    assert not any((tmp_path / d).exists() for d in "abc")


def test_refine_with_image_only_loop_targets(body, frame, normals_checkpoint,
                                             tmp_path) -> None:
    record = refine_frame(frame.crop, frame.fit, tmp_path / "r",
                          {**REFINE, "loop_normals": "noprior"}, normals_checkpoint,
                          body=body)
    assert record["settings"]["loop_normals"] == "noprior"
    assert record["loop_normals_checkpoint"] == "packaged"
    assert (tmp_path / "r" / NORMAL_FRONT).is_file()


# ---------------------------------------------------------------- reconstruct


def test_reconstruction_hugs_the_body_given_its_own_normals(body, frame, raw) -> None:
    from icon.geometry.query import MeshQuery

    path, stats = raw
    mesh = _mesh(path)
    assert stats["vertices"] == len(mesh.vertices) and stats["faces"] == len(mesh.faces)
    assert stats["settings"]["resolution"] == RESOLUTION
    assert stats["topology"]["watertight"]
    assert read_json(path.with_suffix(".json")) == stats
    distance = np.abs(MeshQuery(frame.vertices, body.faces.numpy()).closest(
        np.asarray(mesh.vertices, dtype=np.float32), sign=True).signed_distance)
    cell = (frame.vertices.max(0) - frame.vertices.min(0)).max() / RESOLUTION
    assert np.median(distance) < 0.5 * cell, (np.median(distance), cell)
    # the surface covers the person: its front view fills most of the mask
    from icon.render.raycast import RayCaster

    seen = RayCaster(np.asarray(mesh.vertices), np.asarray(mesh.faces), SIZE).render(
        "front", frame.camera).mask
    assert (seen & frame.mask).sum() / frame.mask.sum() > 0.8
    assert (seen & ~_dilate(frame.mask)).sum() == 0  # the visual hull bounds it


# ---------------------------------------------------------------- clean


def test_clean_removes_the_specks_beside_the_person(tmp_path) -> None:
    """A raw surface with two far-away specks: clean keeps the person, removes both."""
    import trimesh

    from icon.post.export import write_ply

    person = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    specks = [trimesh.creation.icosphere(subdivisions=1, radius=0.02).apply_translation(t)
              for t in ((1.0, 0.0, 0.0), (0.0, 1.2, 0.0))]
    mesh = trimesh.util.concatenate([person, *specks])
    raw = tmp_path / "raw.ply"
    write_ply(raw, np.asarray(mesh.vertices), np.asarray(mesh.faces))
    record = clean_frame(raw, tmp_path / "mesh", {"remesh_edge_m": None,
                                                  "smooth_iterations": 0})
    assert record["components_removed"] == 2 and record["watertight"] is True
    assert record["output"]["faces"] == len(person.faces)


def test_clean_writes_a_watertight_mesh_in_three_formats(cleaned) -> None:
    from icon.render.camera import GLTF_FROM_BODY

    out, record = cleaned
    assert sorted(p.name for p in out.iterdir()) == sorted(CLEAN_FILES)
    # the reconstruction already kept its largest piece: nothing for clean to remove
    assert record["watertight"] is True and record["components_removed"] == 0
    assert read_json(out / CLEAN_RECORD) == record
    ply, obj, glb = (_mesh(out / n) for n in (MESH_PLY, MESH_OBJ, MESH_GLB))
    assert len(ply.faces) == record["output"]["faces"] == len(obj.faces) == len(glb.faces)
    np.testing.assert_allclose(obj.vertices, ply.vertices, atol=1e-5)
    np.testing.assert_allclose(glb.vertices, ply.vertices @ GLTF_FROM_BODY.T, atol=1e-5)
    assert record["settings"]["fill_holes"] == 100


def test_clean_settings_reach_the_cleaner(raw, tmp_path) -> None:
    record = clean_frame(raw[0], tmp_path / "m", {"smooth_iterations": 2})
    assert [s["step"] for s in record["steps"]] == ["repair", "components", "smooth"]
    with pytest.raises(ValueError, match="unknown clean setting"):
        clean_frame(raw[0], tmp_path / "n", {"smooth": 2})


# ---------------------------------------------------------------- colour


def test_colour_takes_the_crops_colours_the_right_way_up(coloured, cleaned) -> None:
    out, record = coloured
    assert sorted(p.name for p in out.iterdir()) == sorted(COLOUR_FILES)
    mesh = _mesh(out / MESH_PLY)
    assert len(mesh.vertices) == record["vertices"]
    assert len(mesh.vertices) == len(_mesh(cleaned[0] / MESH_PLY).vertices)
    colours = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(int)
    z = np.asarray(mesh.vertices)[:, 2]
    top, bottom = colours[z > np.quantile(z, 0.8)], colours[z < np.quantile(z, 0.2)]
    assert (top[:, 0] > top[:, 2]).mean() > 0.9  # red above the waist
    assert (bottom[:, 2] > bottom[:, 0]).mean() > 0.9  # blue below
    assert 0.2 < record["seen_fraction"] < 0.8
    assert 0.03 < record["head_fraction"] < 0.2 and record["unseen_head"] == "diffuse"
    glb = _mesh(out / MESH_GLB)
    assert len(glb.vertices) == len(mesh.vertices)


def test_colour_with_a_texture_writes_the_textured_obj_and_glb(
        body, cleaned, frame, oracle_refine_dir, coloured, tmp_path) -> None:
    """``colour.texture``: the same vertex-coloured files, and the textured OBJ (with its
    material and image) and GLB, whose front half is the crop on the person."""
    out = tmp_path / "000000"
    record = colour_frame(cleaned[0], frame.crop, oracle_refine_dir, out, body=body,
                          texture=True)
    assert sorted(p.name for p in out.iterdir()) == sorted(COLOUR_FILES + TEXTURED_FILES)
    plain_out, plain = coloured
    assert (out / MESH_PLY).read_bytes() == (plain_out / MESH_PLY).read_bytes()
    assert record["texture"] == [SIZE, 2 * SIZE] and plain["texture"] is None
    assert 0.3 < record["texture_front_faces"] < 0.7
    image = read_image(out / TEXTURED_PNG)
    crop = read_image(frame.crop)
    np.testing.assert_array_equal(image[:, :SIZE][frame.mask], crop[frame.mask][:, :3])
    glb = _mesh(out / TEXTURED_GLB)
    assert len(glb.faces) == record["faces"]
    obj = (out / TEXTURED_OBJ).read_text()
    assert "mtllib textured.mtl" in obj and "map_Kd textured.png" in (
        out / TEXTURED_MTL).read_text()
    with pytest.raises(ValueError, match="texture"):
        colour_settings({"texture": "yes"})
    with pytest.raises(ValueError, match="unknown colour setting"):
        colour_settings({"textures": True})
    assert colour_settings(None) == {"texture": False}


def test_colour_pictures(coloured, frame) -> None:
    out, _ = coloured
    overlay = read_image(out / MESH_OVERLAY)
    crop = read_image(frame.crop)
    assert overlay.shape == crop.shape
    outside = ~_dilate(frame.mask)
    np.testing.assert_array_equal(overlay[outside], crop[outside])  # the mesh is on the person
    assert np.abs(overlay[frame.mask].astype(int) - crop[frame.mask]).mean() > 5
    turntable = read_image(out / TURNTABLE)
    assert turntable.shape == (SIZE, TURNTABLE_VIEWS * SIZE, 3)
    front = turntable[:, :SIZE].astype(int)
    person = np.any(front < 250, axis=-1)  # on the white background
    rows = np.nonzero(person.any(axis=1))[0]
    quarter = slice(rows[0], rows[0] + (rows[-1] - rows[0]) // 4)
    upper = front[quarter][person[quarter]]
    assert (upper[:, 0] > upper[:, 2]).mean() > 0.7  # upright: red at the top


def test_mesh_sheet_has_a_row_per_frame(coloured, tmp_path) -> None:
    out, _ = coloured
    path = mesh_sheet([out, out], tmp_path / "sheet.png", tile_height=40)
    sheet = read_image(path)
    # one column (5:1 tiles), two rows of 40 px; each tile = overlay + 4 turntable views
    assert sheet.shape == (80, 5 * 40, 3)
    with pytest.raises(ValueError, match="no frames"):
        mesh_sheet([], tmp_path / "empty.png")


# ---------------------------------------------------------------- the workflow

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE_TIMEOUT_S = 600


def _snakemake(workdir: Path, *configs: Path, dry: bool = False):
    command = [sys.executable, "-m", "snakemake", "--snakefile", REPO / "Snakefile",
               "--workflow-profile", REPO / "profiles" / "default", "--cores", "1",
               "--directory", workdir, *(["-n"] if dry else []), "--configfile", *configs]
    return subprocess.run([str(c) for c in command], cwd=REPO, capture_output=True,
                          text=True, timeout=SNAKEMAKE_TIMEOUT_S, check=False)


def _jobs(output: str) -> dict[str, int]:
    import re

    if "Nothing to be done" in output:
        return {}
    table = output.split("Job stats:")[1].split("\n\n")[0]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.MULTILINE)}


@pytest.mark.workflow
@pytest.mark.slow
def test_workflow_runs_the_chain_and_reruns_only_what_changed(tmp_path,
                                                             flat_normals_checkpoint):
    """One image through both jobs; then a changed clean setting reruns the meshes job, in
    which only clean and what follows run (the rest restored from the memo), and a changed
    refine setting nothing before refine."""
    from skimage import data

    (tmp_path / "input").mkdir()
    write_image(tmp_path / "input" / "person.png", data.astronaut())
    workdir = tmp_path / "work"
    workdir.mkdir()
    cfg = {"input_dir": str(tmp_path / "input"), "frames": {"max_frames": 1},
           "segment": {"size": SIZE}, "hps": {"iterations": 5, "silhouette_size": 32},
           "normals": {"checkpoint": str(flat_normals_checkpoint)},
           "refine": {"iterations": 2, "size": LOOP, "snapshot_every": 1},
           "reconstruct": {"resolution": RESOLUTION}}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    base = REPO / "config" / "config.yaml"

    result = _snakemake(workdir, base, config)
    assert result.returncode == 0, result.stdout + result.stderr
    frame = read_json(workdir / "results/person/fit/index.json")["fitted"][0]
    for rel in [f"results/person/refine/{frame}/{n}" for n in REFINE_FILES] + \
            [f"results/person/mesh_raw/{frame}.ply", f"results/person/mesh_raw/{frame}.json"] + \
            [f"results/person/mesh/{frame}/{n}" for n in CLEAN_FILES] + \
            [f"results/person/coloured/{frame}/{n}" for n in COLOUR_FILES] + \
            ["results/person/mesh_sheet.png", "logs/meshes/person.log",
             "benchmarks/meshes/person.tsv", "benchmarks/observe/person.tsv"]:
        assert (workdir / rel).is_file(), rel
    assert read_json(workdir / f"results/person/refine/{frame}/refine.json")["iterations"] == 2
    assert _jobs((r := _snakemake(workdir, base, config, dry=True)).stdout + r.stderr) == {}

    def restored(job: str) -> dict[str, int]:
        """stage -> 1 if the last run of ``job`` restored it from the memo, else 0."""
        stages = read_json(workdir / f"logs/{job}/person.json")["stages"]
        return {name: s["restored"] for name, s in stages.items()}

    refined = workdir / f"results/person/refine/{frame}/refine.json"
    before = refined.read_bytes()
    body = workdir / f"results/person/refine/{frame}/refined_body.json"
    first_body = body.read_bytes()
    changed = tmp_path / "clean.yaml"
    changed.write_text(yaml.safe_dump({"clean": {"smooth_iterations": 1}}))
    out = _snakemake(workdir, base, config, changed, dry=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert _jobs(out.stdout + out.stderr) == {"meshes": 1, "all": 1, "total": 2}
    out = _snakemake(workdir, base, config, changed)
    assert out.returncode == 0, out.stdout + out.stderr
    assert restored("meshes") == {"refine": 1, "reconstruct": 1, "clean": 0, "colour": 0,
                                  "mesh_sheet": 0}
    assert refined.read_bytes() == before
    assert read_json(workdir / f"results/person/mesh/{frame}/clean.json")[
        "settings"]["smooth_iterations"] == 1

    changed.write_text(yaml.safe_dump({"refine": {"lr": 0.02}}))
    out = _snakemake(workdir, base, config, changed, dry=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert _jobs(out.stdout + out.stderr) == {"meshes": 1, "all": 1, "total": 2}
    out = _snakemake(workdir, base, config, changed)
    assert out.returncode == 0, out.stdout + out.stderr
    assert restored("meshes") == {"refine": 0, "reconstruct": 0, "clean": 0, "colour": 0,
                                  "mesh_sheet": 0}
    assert read_json(refined)["settings"]["lr"] == 0.02

    # back to the first settings (the memo keeps the last run of each stage): run again,
    # the same body as the first time
    out = _snakemake(workdir, base, config)
    assert out.returncode == 0, out.stdout + out.stderr
    assert restored("meshes")["refine"] == 0 and body.read_bytes() == first_body
