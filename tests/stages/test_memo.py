"""The stage memo: a stage with the same settings, inputs and code is restored (hard links,
the same bytes), anything else runs; a kept file changed in place is not trusted."""

from pathlib import Path

import pytest

from icon.stages import memo as memo_module
from icon.stages.memo import Memo, input_digest, stage_key, tree_digest


class Stage:
    """A stage writing ``out/<name>.txt`` from ``src`` and its setting, counting runs."""

    def __init__(self, src: Path, out: Path) -> None:
        self.src, self.out, self.calls = src, out, 0

    def __call__(self, setting: int) -> None:
        self.calls += 1
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "a.txt").write_text(f"{self.src.read_text()} x{setting}")
        (self.out / "sub").mkdir(exist_ok=True)
        (self.out / "sub" / "b.bin").write_bytes(bytes([setting]) * 10)


def run(m: Memo, stage: Stage, setting: int) -> bool:
    return m.run("stage", "item", settings={"k": setting}, inputs=[stage.src, None],
                 outputs=[stage.out], compute=lambda: stage(setting))


@pytest.fixture
def scene(tmp_path: Path):
    src = tmp_path / "input.txt"
    src.write_text("hello")
    return Memo(tmp_path / ".memo"), Stage(src, tmp_path / "out")


def test_same_key_restores_by_hard_link(scene) -> None:
    m, stage = scene
    assert run(m, stage, 1) is False and stage.calls == 1
    first = tree_digest(stage.out)
    import shutil

    shutil.rmtree(stage.out)  # what Snakemake does before it reruns a job
    assert run(m, stage, 1) is True and stage.calls == 1
    assert tree_digest(stage.out) == first
    kept = m.root / "stage" / "item" / "out0"
    assert (stage.out / "a.txt").stat().st_ino == (kept / "a.txt").stat().st_ino
    assert m.summary() == {"stage": {"runs": 2, "restored": 1,
                                     "seconds": m.summary()["stage"]["seconds"]}}


def test_other_settings_inputs_or_code_run_again(scene, monkeypatch) -> None:
    m, stage = scene
    run(m, stage, 1)
    assert run(m, stage, 2) is False and stage.calls == 2  # settings
    assert (stage.out / "a.txt").read_text() == "hello x2"
    assert run(m, stage, 2) is True and stage.calls == 2
    stage.src.write_text("world")  # input bytes
    assert run(m, stage, 2) is False and stage.calls == 3
    monkeypatch.setattr(memo_module, "code_fingerprint", lambda: "other code")
    assert run(m, stage, 2) is False and stage.calls == 4


def test_a_kept_file_changed_in_place_is_not_trusted(scene) -> None:
    m, stage = scene
    run(m, stage, 1)
    with (stage.out / "a.txt").open("a") as f:  # in place: the kept link changes too
        f.write(" edited")
    assert run(m, stage, 1) is False and stage.calls == 2
    assert (stage.out / "a.txt").read_text() == "hello x1"


def test_disabled_memo_runs_and_keeps_nothing(tmp_path: Path, scene) -> None:
    _, stage = scene
    m = Memo(tmp_path / "off", enabled=False)
    assert run(m, stage, 1) is False and run(m, stage, 1) is False and stage.calls == 2
    assert not (tmp_path / "off").exists()


def test_a_missing_output_is_an_error(scene) -> None:
    m, stage = scene
    with pytest.raises(FileNotFoundError, match="did not write this output"):
        m.run("stage", "item", settings=None, inputs=[stage.src],
              outputs=[stage.out / "never.txt"], compute=lambda: None)


def test_keys_and_digests(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    for folder in (a, b):
        (folder / "x").mkdir(parents=True)
        (folder / "x" / "f.txt").write_text("same")
    assert input_digest(a) == input_digest(b)  # names and bytes, not where
    (b / "x" / "g.txt").write_text("")
    assert input_digest(a) != input_digest(b)
    assert stage_key("s", {"a": 1, "b": 2}, [a]) == stage_key("s", {"b": 2, "a": 1}, [a])
    assert stage_key("s", None, [a]) != stage_key("t", None, [a])
    assert stage_key("s", None, [a, None]) != stage_key("s", None, [a])
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        input_digest(tmp_path / "nope")
