"""Body refinement loop: recovery of a perturbed body from oracle normals, the back-normal
term, early stopping, the re-prediction schedule, and the drawings."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from icon.body.anny_body import example_params
from icon.body.perturb import perturb_params
from icon.io import read_image
from icon.refine import (
    RefineSettings,
    loop_gif,
    loss_curve_png,
    overlay_png,
    refine_body,
    refine_losses,
    render_snapshots,
)
from icon.render.camera import OrthoCamera
from icon.render.diff import DiffRenderer

SIZE = 128


@dataclasses.dataclass
class Scene:
    """A target body, its camera and its exact render: what an oracle predictor returns."""

    params: object
    vertices: torch.Tensor  # (V, 3) body frame
    camera: OrthoCamera
    front: torch.Tensor  # (3, H, W)
    back: torch.Tensor
    mask: np.ndarray  # (H, W) bool

    def oracle(self, calls: list | None = None):
        def predict(body_front, body_back):
            if calls is not None:
                calls.append((body_front.clone(), body_back.clone()))
            return self.front, self.back
        return predict


@pytest.fixture(scope="module")
def scene(body):
    p = example_params(body)
    with torch.no_grad():
        v = body(p).vertices[0]
        cam = OrthoCamera.fit(v.numpy(), image_size=SIZE)
        maps = DiffRenderer(body.faces, size=SIZE).render(cam.to_ndc(v))
    return Scene(params=p, vertices=v, camera=cam, front=maps.normal_front.permute(2, 0, 1),
                 back=maps.normal_back.permute(2, 0, 1), mask=maps.mask.numpy())


def _vertex_error(body, params, target) -> float:
    with torch.no_grad():
        return float((body(params).vertices[0] - target).norm(dim=-1).mean())


@pytest.fixture(scope="module")
def refined(body, scene):
    start = perturb_params(body, scene.params, np.random.default_rng(0))
    settings = RefineSettings(size=SIZE, snapshot_every=10)
    return start, refine_body(body, start, scene.camera, scene.mask, scene.oracle(), settings)


def test_recovers_perturbed_body(body, scene, refined):
    start, res = refined
    before = _vertex_error(body, start, scene.vertices)
    after = _vertex_error(body, res.params, scene.vertices)
    # measured: 106 mm -> 41 mm (seeds 1, 2: 94 -> 28, 105 -> 28)
    assert before > 0.08
    assert after <= 0.6 * before
    h = res.history
    assert len(h) == res.iterations and all(len(v) == len(h) for v in h.as_dict().values())
    assert h.total[-1] < 0.5 * h.total[0]
    assert h.normal_front[-1] < h.normal_front[0] and h.normal_back[-1] < h.normal_back[0]
    assert h.silhouette[-1] < h.silhouette[0]
    lower, upper = body.bounds()
    x = body.pack(res.params)
    assert (x >= lower).all() and (x <= upper).all() and not x.requires_grad


def test_translation_stays_in_the_image_plane(body, scene, refined):
    start, res = refined
    view = torch.as_tensor(scene.camera.rotation[2], dtype=res.params.transl.dtype)
    moved = res.params.transl[0] - start.transl[0]
    assert abs(float(moved @ view)) < 1e-6  # depth: invisible to an orthographic camera


def test_back_term_contributes(body, scene):
    p = perturb_params(body, scene.params, np.random.default_rng(1))
    pose = p.body_pose.clone().requires_grad_(True)
    renderer = DiffRenderer(body.faces, size=SIZE)
    maps = renderer.render(scene.camera.to_ndc(body(dataclasses.replace(p, body_pose=pose))
                                               .vertices[0]))
    mask = torch.from_numpy(scene.mask)
    # the body's own front map as the front target: only the back term can be non-zero
    own_front = maps.normal_front.detach().permute(2, 0, 1)
    losses = refine_losses(maps, own_front, scene.back, mask,
                           RefineSettings(size=SIZE, lambda_silhouette=0.0, lambda_normal=2.0))
    assert losses.normal_front.item() == 0.0
    assert losses.normal_back.item() > 0.05
    assert losses.total.item() == pytest.approx(2.0 * losses.normal_back.item())
    (grad,) = torch.autograd.grad(losses.total, pose)
    assert float(grad.abs().sum()) > 0

    # refining on the back normals alone moves the body towards the target
    back_only = RefineSettings(size=SIZE, iterations=15, front_weight=0.0,
                               lambda_silhouette=0.0, patience=None)
    res = refine_body(body, p, scene.camera, scene.mask, scene.oracle(), back_only)
    assert res.history.normal_back[-1] < 0.6 * res.history.normal_back[0]  # measured 0.35
    assert _vertex_error(body, res.params, scene.vertices) < \
        0.8 * _vertex_error(body, p, scene.vertices)


def test_silhouette_term_weighs_uncovered_mask_apart(body, scene):
    """w_U = 1 is the paper's mean |S_body - S_mask|; w_U = 0 keeps only the body outside
    the mask; a mask that covers the whole body costs nothing at w_U = 0."""
    p = perturb_params(body, scene.params, np.random.default_rng(2))
    renderer = DiffRenderer(body.faces, size=SIZE)
    maps = renderer.render(scene.camera.to_ndc(body(p).vertices[0].detach()))
    mask = torch.from_numpy(scene.mask)
    sil = maps.silhouette.detach()

    def term(w: float, m: torch.Tensor) -> float:
        settings = RefineSettings(size=SIZE, lambda_normal=0.0, uncovered_weight=w)
        return refine_losses(maps, scene.front, scene.back, m, settings).silhouette.item()

    diff = sil - mask.to(sil.dtype)
    assert term(1.0, mask) == pytest.approx(float(diff.abs().mean()), rel=1e-6)
    outside = float(diff.clamp(min=0).mean())
    uncovered = float((-diff).clamp(min=0).mean())
    assert outside > 1e-3 and uncovered > 1e-3  # the perturbed body is off both ways
    assert term(0.0, mask) == pytest.approx(outside, rel=1e-6)
    assert term(0.25, mask) == pytest.approx(outside + 0.25 * uncovered, rel=1e-6)
    everything = torch.ones_like(mask, dtype=sil.dtype)
    assert term(0.0, everything) == 0.0 and term(1.0, everything) > 0.1
    with pytest.raises(ValueError, match="uncovered_weight"):
        RefineSettings(uncovered_weight=-1.0)


def test_early_stop_on_plateau(body, scene):
    p = perturb_params(body, scene.params, np.random.default_rng(2))
    flat = RefineSettings(size=SIZE, iterations=20, lr=0.0, patience=3)
    res = refine_body(body, p, scene.camera, scene.mask, scene.oracle(), flat)
    assert res.stopped_early and res.iterations == 4  # best at 0, then 3 without progress
    assert len(set(res.history.total)) == 1
    no_stop = dataclasses.replace(flat, iterations=6, patience=None)
    res = refine_body(body, p, scene.camera, scene.mask, scene.oracle(), no_stop)
    assert not res.stopped_early and res.iterations == 6


@pytest.mark.parametrize("every", [1, 3, 4])
def test_predictor_called_every_k_iterations(body, scene, every):
    p = perturb_params(body, scene.params, np.random.default_rng(3))
    calls: list = []
    settings = RefineSettings(size=SIZE, iterations=7, repredict_every=every, patience=None)
    big_mask = np.kron(scene.mask, np.ones((2, 2), bool))  # resized to the loop's size
    res = refine_body(body, p, scene.camera, big_mask, scene.oracle(calls), settings)
    assert res.predictor_calls == len(calls) == math.ceil(7 / every)
    for front, back in calls:
        assert front.shape == back.shape == (3, SIZE, SIZE) and not front.requires_grad
        on = front.abs().sum(0) > 0
        torch.testing.assert_close(front.norm(dim=0)[on], torch.ones(int(on.sum())))
        assert torch.equal(on, back.abs().sum(0) > 0)
    if every < 7:  # later calls see the moved body, not the first one again
        assert not torch.equal(calls[0][0], calls[1][0])


def test_loop_is_bit_identical_run_after_run(body, scene, two_threads):
    # the face normals' gathers (vertices[faces]) exceed torch's GRAIN_SIZE, where,
    # unguarded, their gradient scatter uses float atomics
    start = perturb_params(body, scene.params, np.random.default_rng(1))
    settings = RefineSettings(size=SIZE, iterations=8, patience=None)
    runs = set()
    for _ in range(2):
        res = refine_body(body, start, scene.camera, scene.mask, scene.oracle(), settings)
        runs.add(b"".join(a.tobytes() for a in res.params.as_numpy().values()))
    assert len(runs) == 1


def test_bad_inputs(body, scene):
    p = scene.params
    small = RefineSettings(size=SIZE, iterations=2)
    wrong = torch.zeros(3, SIZE // 2, SIZE // 2)
    with pytest.raises(ValueError, match="expected \\(3, 128, 128\\)"):
        refine_body(body, p, scene.camera, scene.mask, lambda f, b: (wrong, wrong), small)
    two = body.default_params(2)
    with pytest.raises(ValueError, match="one body"):
        refine_body(body, two, scene.camera, scene.mask, scene.oracle(), small)
    with pytest.raises(ValueError, match="unknown field"):
        RefineSettings(optimize=("betas",))


def test_drawings(body, scene, refined, tmp_path):
    _, res = refined
    # every 10th iteration and the last (early stopping decides which that is)
    assert res.snapshot_iterations == sorted(set(range(0, res.iterations, 10)) | {res.iterations})
    curve = loss_curve_png(res.history, tmp_path / "loss.png")
    assert read_image(curve).shape == (400, 640, 3)

    image = np.full((256, 256, 3), 90, np.uint8)
    before = overlay_png(image, scene.mask, res.normal_before, res.normal_after,
                         tmp_path / "overlay.png")
    img = read_image(before)
    assert img.shape == (SIZE, 2 * SIZE, 3)
    assert not np.array_equal(img[:, :SIZE], img[:, SIZE:])  # the body moved

    frames = render_snapshots(res.snapshots, body.faces, scene.camera, size=64,
                              labels=[f"it {i}" for i in res.snapshot_iterations])
    assert len(frames) == len(res.snapshots) and frames[0].shape == (64, 64, 3)
    gif = loop_gif(frames, tmp_path / "loop.gif")
    import imageio.v3 as iio

    back = iio.imread(gif, index=None)
    assert back.shape[0] == len(frames) and back.shape[1:3] == (64, 64)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loop.gif", "loss.png", "overlay.png"]


def test_image_only_loop_networks_predict_once_and_final_normals_come_from_net(body, scene):
    """With an image-only pair as ``loop_net`` the loop's targets are predicted once (they
    do not depend on the body) and the final maps come from ``net``, which sees the body."""
    from icon.normals.model import NormalPair
    from icon.refine.infer import refine_with_networks

    torch.manual_seed(0)
    net, loop_net = NormalPair(use_body=True).eval(), NormalPair(use_body=False).eval()
    seen = {"net": 0, "loop_net": 0}

    def counting(pair, name):
        forward = pair.forward

        def wrapped(*args, **kwargs):
            seen[name] += 1
            return forward(*args, **kwargs)
        pair.forward = wrapped

    counting(net, "net")
    counting(loop_net, "loop_net")
    rgb = np.full((SIZE, SIZE, 3), 128, np.uint8)
    p = perturb_params(body, scene.params, np.random.default_rng(4))
    settings = RefineSettings(size=SIZE, iterations=5, repredict_every=1, patience=None)
    out = refine_with_networks(body, p, scene.camera, rgb, scene.mask, net, settings,
                               loop_net=loop_net)
    assert out.result.predictor_calls == 5
    assert seen == {"net": 1, "loop_net": 1}  # net: the final maps only
    assert out.cloth_front.shape == (SIZE, SIZE, 3)
    with pytest.raises(ValueError, match="loop_normals"):
        RefineSettings(loop_normals="body")
