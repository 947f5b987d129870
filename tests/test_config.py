"""Config validation: defaults, and error messages that name the key."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from icon.config import DEFAULT_SCHEMA_PATH, ConfigError, load_config, validate_config

REPO = Path(__file__).resolve().parents[1]
EXPECTED_DEFAULTS = {
    "input_dir": "resources/demo/input",
    "memo": True,
    "frames": {"stride": 1, "fps": None, "max_frames": 100, "max_side": 1024},
    "segment": {"size": 512, "margin": 0.1, "threshold": 0.5, "min_area": 0.005},
    "hps": {"params_dir": None, "video": None, "iterations": 150, "silhouette_size": 256,
            "w_keypoints": 1.0, "w_bones": 32.0, "w_silhouette": 1.0, "w_pose_prior": 0.005,
            "w_shape_prior": 0.01, "w_smooth": 0.1, "lifter": None},
    "synth": {"seed": 0, "shards": {"train": 2, "val": 1, "test-fp": 1, "test-nfp": 1},
              "subjects_per_shard": 4, "views": 12, "size": 512, "resolution": 256,
              "cloth": "drape", "look": "photo"},
    "train_implicit": {"steps": 3000, "batch_size": 8192, "lr": 0.001, "lr_final": 0.0001,
                       "seed": 0, "val_every": 250, "checkpoint_every": None,
                       "use_body_normal": True, "robust_fraction": 0.0,
                       "fitted_fraction": 0.0,
                       "view_stride": 1, "silhouette": True, "domain_samples": 4096,
                       "init_from": None},
    "train_normals": {"steps": 1500, "batch_size": 8, "crop": 256, "lr": 0.001,
                      "lr_final": 5e-05, "detail_weight": 2.0, "perturb_prob": 0.75,
                      "fitted_prob": 0.0, "fill_prob": 0.0, "reshape_prob": 0.0,
                      "pattern_prob": 0.0,
                      "leak_weight": 0.0, "seed": 0,
                      "val_every": 100, "checkpoint_every": None, "val_samples": 24,
                      "noprior": True, "prior": True,
                      "l1_control_steps": 0, "precision": "auto", "max_train_samples": None,
                      "init_from": None, "noprior_from_prior": False},
    "normals": {"checkpoint": None, "noprior_checkpoint": None},
    "refine": {"iterations": 20, "size": 256, "lambda_normal": 6.0, "lambda_silhouette": 160.0,
               "uncovered_weight": 1.0, "front_weight": 1.0, "back_weight": 1.0, "lr": 0.01,
               "repredict_every": 2,
               "patience": 10, "tolerance": 0.001,
               "optimize": ["shape", "global_orient", "body_pose", "transl"],
               "snapshot_every": 5, "loop_normals": "noprior", "mirror_normals": True},
    "reconstruct": {"checkpoint": None, "resolution": 256, "margin_m": 0.15,
                    "use_body_normal": True, "thin_radius_m": 0.0, "thin_body_m": 0.03,
                    "depth_carve_m": 0.03},
    "clean": {"repair": True, "keep_largest": True, "min_component_fraction": 0.0,
              "fill_holes": 100, "remesh_edge_m": None, "remesh_iterations": 10,
              "smooth_iterations": 0, "smoother": "taubin"},
    "colour": {"texture": False},
    "avatar": {"subjects": "videos", "min_frames": 2, "max_frames": 48, "resolution": 160,
               "influences": 4, "texture_size": 1024,
               "motion": {"family": "dance", "keys": 4, "frames_per_key": 6, "seed": 0},
               "train": {"seed": 0, "device": None, "points_per_frame": 12288,
                         "skin_steps": 200, "shape_steps": 1000, "pose_dim": 32,
                         "unseen_weight": 0.1, "max_offset_m": 0.15,
                         "consensus_fraction": 0.25, "consensus_radius_m": 0.02,
                         "log_every": 25, "checkpoint_every": 200}},
    "animate": {"fps": None, "smooth_sigma": 1.0, "resolution": 160, "influences": 4,
                "size": 256},
    "evaluate": {"subjects": 5, "seed": 0, "resolution": 256, "samples": 20000,
                 "normal_size": 512, "rows": None, "implicit": None,
                 "implicit_nobodynormal": None, "implicit_7d": None,
                 "global_model": None},
}


def error_of(cfg: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as info:
        validate_config(cfg)
    return str(info.value)


def test_defaults_filled() -> None:
    assert validate_config({}) == EXPECTED_DEFAULTS


def test_command_line_strings_become_the_types_the_schema_asks_for() -> None:
    """Snakemake's --config reads nested values with YAML's base loader: all strings."""
    from snakemake.cli import parse_config

    cfg = parse_config(['colour={"texture": true}', 'refine={"iterations": 30, '
                        '"lambda_normal": 2.5, "loop_normals": "prior"}',
                        'frames={"fps": null}'])
    assert cfg["colour"]["texture"] == "true"  # what Snakemake hands the workflow
    out = validate_config(cfg)
    assert out["colour"]["texture"] is True
    assert out["refine"]["iterations"] == 30 and out["refine"]["lambda_normal"] == 2.5
    assert out["refine"]["loop_normals"] == "prior" and out["frames"]["fps"] is None
    assert "colour.texture" in error_of({"colour": {"texture": "yes"}})
    assert "refine.iterations" in error_of({"refine": {"iterations": "2.5"}})


def test_partial_section_keeps_other_defaults_and_input_untouched() -> None:
    cfg = {"frames": {"stride": 2}, "segment": None}
    out = validate_config(cfg)
    assert out["frames"] == {**EXPECTED_DEFAULTS["frames"], "stride": 2}
    assert out["segment"] == EXPECTED_DEFAULTS["segment"]  # a null section counts as empty
    assert cfg == {"frames": {"stride": 2}, "segment": None}


def test_shipped_config_matches_schema_defaults() -> None:
    assert load_config(REPO / "config" / "config.yaml") == EXPECTED_DEFAULTS


def test_schema_documents_every_key() -> None:
    def walk(schema: dict, path: str) -> None:
        if schema.get("type") == "object":
            assert schema.get("additionalProperties") is False, path
            for key, sub in schema["properties"].items():
                assert sub.get("description"), f"{path}.{key} lacks a description"
                assert "default" in sub, f"{path}.{key} lacks a default"
                walk(sub, f"{path}.{key}")

    walk(yaml.safe_load(DEFAULT_SCHEMA_PATH.read_text()), "config")


def test_unknown_nested_key_is_named_with_allowed_keys() -> None:
    assert error_of({"frames": {"strid": 2}}) == (
        "config key 'frames.strid' is not allowed "
        "(allowed keys: stride, fps, max_frames, max_side); did you mean 'stride'?")


def test_unknown_top_level_key() -> None:
    assert error_of({"threads": 4}).startswith(
        "config key 'threads' is not allowed "
        "(allowed keys: input_dir, memo, frames, segment, hps, normals, refine, reconstruct, "
        "clean, colour, avatar, animate, synth, train_implicit, train_normals, evaluate)")


def test_avatar_train_defaults_are_the_library_defaults() -> None:
    """The schema's avatar.train defaults are AvatarSettings' (one source of truth)."""
    from icon.avatar.train import AvatarSettings

    library = AvatarSettings().as_dict()
    for key, value in EXPECTED_DEFAULTS["avatar"]["train"].items():
        assert library[key] == value, key


def test_animate_defaults_are_the_stage_defaults() -> None:
    """The schema's animate defaults are AnimateSettings' (one source of truth)."""
    import dataclasses

    from icon.stages.animate import AnimateSettings

    assert dataclasses.asdict(AnimateSettings()) == EXPECTED_DEFAULTS["animate"]


@pytest.mark.parametrize("cfg, message", [
    ({"segment": {"margin": -1}}, "config key 'segment.margin' = -1: must be >= 0"),
    ({"segment": {"threshold": 1}}, "config key 'segment.threshold' = 1: must be < 1"),
    ({"frames": {"fps": 0}}, "config key 'frames.fps' = 0: must be > 0"),
    ({"frames": {"stride": "two"}}, "config key 'frames.stride' = 'two': must be an integer"),
    ({"frames": {"stride": True}}, "config key 'frames.stride' = true: must be an integer"),
    ({"frames": {"max_side": 100.5}},
     "config key 'frames.max_side' = 100.5: must be an integer or null"),
    ({"frames": 3}, "config key 'frames' = 3: must be a mapping of keys to values"),
    ({"input_dir": ""}, "config key 'input_dir' = '': must not be empty"),
])
def test_bad_value_names_key_and_rule(cfg: dict, message: str) -> None:
    assert error_of(cfg) == message


def test_every_problem_is_reported() -> None:
    lines = error_of({"frames": {"stride": 0, "fps": -1}, "segment": {"sise": 3}}).splitlines()
    assert len(lines) == 3
    assert any("'frames.stride'" in line for line in lines)
    assert any("'frames.fps'" in line for line in lines)
    assert any("'segment.sise'" in line for line in lines)


def test_load_config_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.yaml")
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("frames: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml is not valid YAML"):
        load_config(bad_yaml)
    a_list = tmp_path / "list.yaml"
    a_list.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must hold a mapping"):
        load_config(a_list)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("segment:\n  margin: -1\n")
    with pytest.raises(ConfigError, match=r"wrong.yaml: config key 'segment.margin'"):
        load_config(wrong)


def test_config_error_is_a_value_error() -> None:
    assert issubclass(ConfigError, ValueError)
