"""FlowNetS pretraining on simvo's exact flow (issue 23): the network's layout, the loss, the targets the
loader derives from depth + ground truth, the EPE per bin, the checkpoint round trip and the CLI's errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from simvo import geometry as geo
from simvo.cli import main as cli_main
from simvo.data import FrameCache, Normalization
from simvo.data.flow_pairs import FlowAugmentConfig, FlowPairDataset, discover_flow_sequences, pair_flow_target
from simvo.errors import FormatError
from simvo.io import midair
from simvo.io.images import write_color_jpeg, write_depth_png
from simvo.metrics.flow_epe import EpeAccumulator, epe_by_bin
from simvo.models.flownet import FlowNetEncoder, FlowNetS, multiscale_epe
from simvo.models.weights import load_flownet_encoder
from simvo.sensors.optical_flow import flow_from_z_depth, pixel_rays
from test_optical_flow import write_level_record

K64 = geo.intrinsics_from_fov(64, 64, 90.0)


def write_flight(climate_dir, number: int, num_frames: int = 6, step_m=(0.1, 0.0, 0.05), wall_m: float = 4.0,
                 depth: bool = True, seed: int = 0) -> None:
    """A Mid-Air trajectory moving by ``step_m`` per frame in camera axes (x right, y down, z forward),
    level, facing north, before a textured wall ``wall_m`` ahead (range depth written when ``depth``)."""
    rng = np.random.default_rng(seed)
    name = midair.trajectory_name(number)
    g = midair.GT_ROWS_PER_FRAME * (num_frames - 1) + 1
    # camera x right = NED east (+y), camera y down = NED down (+z), camera z forward = NED north (+x)
    cam = np.asarray(step_m, float)
    ned = np.array([cam[2], cam[0], cam[1]])
    pos = np.arange(g)[:, None] * ned / midair.GT_ROWS_PER_FRAME
    paths = {"color_left": [], **({"depth": []} if depth else {})}
    for j in range(num_frames):
        rel = midair.image_relpath("color_left", name, j)
        write_color_jpeg(climate_dir / rel, rng.integers(0, 255, (64, 64, 3), dtype=np.uint8))
        paths["color_left"].append(rel)
        if depth:
            z = np.full((64, 64), wall_m - j * cam[2])
            rel = midair.image_relpath("depth", name, j)
            write_depth_png(climate_dir / rel, (z * np.linalg.norm(pixel_rays(K64, 64, 64), axis=-1)).astype(np.float32))
            paths["depth"].append(rel)
    write_level_record(climate_dir, name, pos, paths)


# ---- the network ------------------------------------------------------------------------------------

def test_flownets_has_flownetpytorch_names_and_shapes():
    """FlowNetPytorch's flownets_bn: deconv4 takes 1026 channels (512 + 512 + 2), predict_flow2 194
    (128 + 64 + 2), conv6_1 is 1024 -> 1024; five outputs at 1/4 ... 1/64 of the input."""
    net = FlowNetS(1.0)
    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert shapes["conv1.0.weight"] == (64, 6, 7, 7) and shapes["conv6.0.weight"] == (1024, 512, 3, 3)
    assert shapes["conv6_1.0.weight"] == (1024, 1024, 3, 3)
    assert shapes["deconv5.0.weight"] == (1024, 512, 4, 4) and shapes["deconv4.0.weight"] == (1026, 256, 4, 4)
    assert shapes["deconv3.0.weight"] == (770, 128, 4, 4) and shapes["deconv2.0.weight"] == (386, 64, 4, 4)
    assert shapes["predict_flow6.weight"] == (2, 1024, 3, 3) and shapes["predict_flow2.weight"] == (2, 194, 3, 3)
    assert shapes["upsampled_flow3_to_2.weight"] == (2, 2, 4, 4)
    small = FlowNetS(0.25).train()
    outs = small(torch.zeros(2, 6, 64, 64))
    assert [tuple(o.shape[-2:]) for o in outs] == [(16, 16), (8, 8), (4, 4), (2, 2), (1, 1)]
    # the encoder's tensors are exactly FlowNetEncoder's
    assert set(small.encoder_state_dict()) == set(FlowNetEncoder(0.25).state_dict())


def test_multiscale_epe_of_exact_outputs_is_zero_and_of_zero_outputs_is_the_weighted_flow_sum():
    """A constant flow (3, 4) px (|f| = 5) on every valid pixel: zero outputs cost weight x 5 x valid cells per scale."""
    target = torch.zeros(2, 2, 64, 64)
    target[:, 0], target[:, 1] = 3.0, 4.0
    valid = torch.ones(2, 64, 64, dtype=torch.bool)
    sizes = [16, 8, 4, 2, 1]
    weights = (0.005, 0.01, 0.02, 0.08, 0.32)
    exact = tuple(torch.stack([torch.full((2, s, s), 3.0), torch.full((2, s, s), 4.0)], 1) for s in sizes)
    assert float(multiscale_epe(exact, target, valid)) == pytest.approx(0.0, abs=1e-5)
    zeros = tuple(torch.zeros(2, 2, s, s) for s in sizes)
    assert float(multiscale_epe(zeros, target, valid)) == pytest.approx(sum(w * 5 * s * s for w, s in zip(weights, sizes)))
    # half the pixels invalid (NaN there): each coarse cell weighs its valid fraction, the mean of the valid flow
    valid[:, :, 32:] = False
    target[:, :, :, 32:] = float("nan")
    assert float(multiscale_epe(zeros, target, valid)) == pytest.approx(
        sum(w * 5 * s * s / 2 for w, s in zip(weights, sizes)), rel=1e-5)
    # div_flow: targets are divided, outputs are in flow / div_flow
    assert float(multiscale_epe(tuple(e / 20 for e in exact), target, valid, div_flow=20.0)) == pytest.approx(0, abs=1e-5)


@pytest.mark.slow
def test_tiny_flownets_learns_shifts_of_a_texture(one_torch_thread):
    """Pairs of a smooth random texture and its copy shifted by an integer (dx, dy) in -2..2 px at 64 px:
    after 150 Adam steps (about 7 s) the multi-scale loss is below 0.6 of its start (measured: 0.51)."""
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    net = FlowNetS(0.125, div_flow=1.0).train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    size = 64

    def batch(n=8):
        tex = rng.standard_normal((n, 3, size + 8, size + 8)).astype(np.float32)
        tex = 3 * torch.nn.functional.avg_pool2d(torch.from_numpy(tex), 5, 1, 2).numpy()
        shifts = rng.integers(-2, 3, size=(n, 2))
        a = tex[:, :, 4:4 + size, 4:4 + size]
        # frame b's pixel x shows frame a's pixel x - dx: content moved by +dx
        b = np.stack([tex[i, :, 4 - dy:4 - dy + size, 4 - dx:4 - dx + size] for i, (dx, dy) in enumerate(shifts)])
        flow = np.broadcast_to(shifts[:, :, None, None], (n, 2, size, size)).astype(np.float32)
        return torch.from_numpy(np.concatenate([a, b], 1)), torch.from_numpy(flow.copy()), torch.ones(n, size, size, dtype=bool)

    losses = []
    for _ in range(150):
        x, f, v = batch()
        loss = multiscale_epe(net(x), f, v)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-10:]) < 0.6 * np.mean(losses[:10])


# ---- targets from depth and ground truth ---------------------------------------------------------------

def test_pair_target_is_simvos_exact_flow_and_scales_to_the_input(rng):
    """Without the occlusion test the target is flow_from_z_depth's flow on the surface pixels that stay in
    frame; at half the size it is the 2 x 2 block mean halved."""
    z = 3.0 + rng.uniform(0, 2, (64, 64))
    z[:10] = 3000.0  # sky
    range_m = z * np.linalg.norm(pixel_rays(K64, 64, 64), axis=-1)
    T = geo.se3_from_rt(geo.rot_y(0.02) @ geo.rot_x(-0.01), [0.05, -0.02, 0.1])
    flow, valid = pair_flow_target(range_m, None, T, occlusion_tolerance=None)
    exact, _, ok = flow_from_z_depth(z, K64, T)
    assert not valid[:10].any() and valid.sum() > 0.6 * 64 * 64
    np.testing.assert_allclose(flow[valid], exact[valid], atol=2e-3)  # float16 depth files / float32 flow
    half, half_valid = pair_flow_target(range_m, None, T, 32, 32, occlusion_tolerance=None)
    blocks = (flow * valid[..., None]).reshape(32, 2, 32, 2, 2).sum((1, 3)) / 4 / 2
    all_valid = valid.reshape(32, 2, 32, 2).all((1, 3))
    np.testing.assert_array_equal(half_valid, all_valid)
    np.testing.assert_allclose(half[all_valid], blocks[all_valid], atol=1e-5)


def test_occluded_and_out_of_frame_pixels_are_masked():
    """A near box (1 m) in front of a wall (4 m), camera 0.2 m right: the wall pixels the box covers in
    frame b are occluded; the left columns of the wall leave the frame (flow -0.2 f / 4 = -1.6 px ... )."""
    z_a = np.full((64, 64), 4.0)
    z_a[24:40, 24:40] = 1.0
    T = geo.se3_from_rt(np.eye(3), [0.2, 0.0, 0.0])  # b right of a: content moves left
    exact_b = np.full((64, 64), 4.0)
    exact_b[24:40, 24 - 6:40 - 6] = 1.0  # the box moves by -0.2 * 32 / 1 = -6.4 px
    rays = np.linalg.norm(pixel_rays(K64, 64, 64), axis=-1)
    flow, valid = pair_flow_target(z_a * rays, exact_b * rays, T)
    assert valid[30, 30] and flow[30, 30, 0] == pytest.approx(-6.4, abs=0.01)  # the box itself is seen
    assert valid[5, 5] and flow[5, 5, 0] == pytest.approx(-1.6, abs=0.01)
    # wall pixels left of the box land under the box in b (x - 1.6 in [17.6, 33.6)): occluded
    assert not valid[30, 20] and not valid[30, 22]
    # the last column stays inside (moves left); a rightward motion pushes the first columns out instead
    flow_r, valid_r = pair_flow_target(z_a * rays, exact_b * rays, geo.se3_from_rt(np.eye(3), [-0.2, 0.0, 0.0]),
                                       occlusion_tolerance=None)
    assert not valid_r[5, 63] and valid_r[5, 0]


def test_dataset_pairs_match_the_exact_flow_forward_reversed_and_static(tmp_path):
    """The loader's pair (a, b) from a written flight: 0.1 m right and 0.05 m forward per frame before a wall
    4 m ahead; time reversal gives the backward flow of the later frame, a static pair zero flow."""
    climate = tmp_path / "Synth" / "sunny"
    write_flight(climate, 0)
    seqs = discover_flow_sequences(tmp_path)
    cache = FrameCache(tmp_path / "cache", 64, 64)
    cache.ensure(seqs[0].frames)
    plain = FlowPairDataset(seqs, cache, Normalization.identity())
    _, _, flow, valid = plain.raw_item(2)
    z = np.full((64, 64), 4.0 - 2 * 0.05)
    T = geo.se3_relative(seqs[0].frames.T_w_cam[2], seqs[0].frames.T_w_cam[3])
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.0, 0.05], atol=1e-9)
    exact, _, _ = flow_from_z_depth(z, K64, T)
    np.testing.assert_allclose(flow[valid], exact[valid], atol=2e-3)
    assert valid.mean() > 0.8
    aug = FlowPairDataset(seqs, cache, Normalization.identity(), seed=0,
                          augment=FlowAugmentConfig(max_stride=2, reverse_probability=1.0, static_probability=0.0,
                                                    flip_probability=0.0, photometric=None, noise_std_max=0.0))
    a, b, flip = aug.frame_indices(1)
    assert b < a and not flip  # reversed
    _, _, back, back_valid = aug.raw_item(1)
    z_a = np.full((64, 64), 4.0 - a * 0.05)
    exact_back, _, _ = flow_from_z_depth(z_a, K64, geo.se3_relative(seqs[0].frames.T_w_cam[a], seqs[0].frames.T_w_cam[b]))
    np.testing.assert_allclose(back[back_valid], exact_back[back_valid], atol=2e-3)
    assert np.median(back[back_valid][:, 0]) > 0  # the camera moves left in reverse: content moves right
    static = FlowPairDataset(seqs, cache, Normalization.identity(), augment=FlowAugmentConfig(
        static_probability=1.0, flip_probability=0.0, photometric=None, noise_std_max=0.0))
    pair, f, v = static[0]
    assert pair.shape == (6, 64, 64) and torch.equal(pair[:3], pair[3:]) and float(f.abs().max()) < 1e-6 and v.all()


def test_flow_sequences_without_depth_are_one_error_line(tmp_path):
    write_flight(tmp_path / "Synth" / "sunny", 0, depth=False)
    with pytest.raises(FormatError, match="none of its 1 trajectories has a depth view"):
        discover_flow_sequences(tmp_path)


# ---- the EPE per bin -------------------------------------------------------------------------------

def test_epe_per_magnitude_bin_on_constructed_flows():
    """Three columns of true flow 0.5, 2 and 5 px (right); the prediction errs by 0.1, 0.3 and 1.0 px."""
    true = np.zeros((4, 3, 2))
    true[:, 0, 0], true[:, 1, 0], true[:, 2, 1] = 0.5, 2.0, 5.0
    pred = true.copy()
    pred[:, 0, 1] += 0.1
    pred[:, 1, 0] -= 0.3
    pred[:, 2, 0] += 0.6
    pred[:, 2, 1] += 0.8  # |(0.6, 0.8)| = 1.0
    valid = np.ones((4, 3), bool)
    valid[0, 2] = False  # one > 3 px pixel left out
    r = epe_by_bin(pred, true, valid)
    assert r["<1px"] == {"epe_px": pytest.approx(0.1), "pixels": 4}
    assert r["1-3px"] == {"epe_px": pytest.approx(0.3), "pixels": 4}
    assert r[">3px"] == {"epe_px": pytest.approx(1.0), "pixels": 3}
    assert r["all"]["epe_px"] == pytest.approx((0.4 + 1.2 + 3.0) / 11) and r["all"]["pixels"] == 11
    acc = EpeAccumulator()
    acc.add(pred, true, valid)
    acc.add(true, true, valid)  # a perfect pair halves every mean
    assert acc.result()["1-3px"]["epe_px"] == pytest.approx(0.15)
    # exactly 1 px and 3 px fall in the upper bin
    assert epe_by_bin(np.zeros((1, 2, 2)), np.array([[[1.0, 0.0], [3.0, 0.0]]]), np.ones((1, 2), bool))[">3px"]["pixels"] == 1


# ---- checkpoints and the command line ------------------------------------------------------------------

def test_flownets_file_round_trip_with_load_flownet_encoder(tmp_path):
    """Our export and a file shaped like a user's real flownets_bn (arch, state_dict, epoch, best_EPE: no
    div_flow, no normalisation) load into FlowNetS and, through load_flownet_encoder, into the encoder."""
    from simvo.training.flow_trainer import flownets_payload, load_flownets

    torch.manual_seed(1)
    net = FlowNetS(0.25, div_flow=1.0)
    ours = tmp_path / "ours.pth.tar"
    torch.save(flownets_payload(net, Normalization.identity(), {"image_width_px": 64}, 3, 0.5), ours)
    real_like = tmp_path / "flownets_bn_like.pth.tar"
    torch.save({"arch": "flownets_bn", "state_dict": {f"module.{k}": v for k, v in net.state_dict().items()},
                "epoch": 300, "best_EPE": 2.459}, real_like)
    for path, div_flow in ((ours, 1.0), (real_like, 20.0)):
        back, _ = load_flownets(path)
        assert back.div_flow == div_flow and back.channel_multiplier == 0.25
        for k, v in net.state_dict().items():
            assert torch.equal(back.state_dict()[k], v), k
        enc = FlowNetEncoder(0.25)
        report = load_flownet_encoder(enc, path)
        assert len(report.matched) == len(enc.state_dict()) and not report.missing and not report.mismatched
        assert all(u.split(".")[0] not in {"conv1", "conv6"} for u in report.unexpected)  # only the decoder is left over
        assert torch.equal(enc.conv3_1[0].weight, net.conv3_1[0].weight)
    # the trainer keeps the normalisation the encoder was pretrained with
    from simvo.training.trainer import _checkpoint_normalization

    assert _checkpoint_normalization(ours) == Normalization.identity()
    assert _checkpoint_normalization(real_like) is None
    encoder_only = tmp_path / "encoder_only.pth.tar"
    torch.save({"state_dict": FlowNetEncoder(0.25).state_dict()}, encoder_only)
    with pytest.raises(FormatError, match="no flow decoder"):
        load_flownets(encoder_only)


def test_train_flow_cli_errors_are_one_line(tmp_path, capsys):
    colour_only = tmp_path / "colour"
    write_flight(colour_only / "Synth" / "sunny", 0, depth=False)
    assert cli_main(["train", "--task", "flow", "--data", str(colour_only), "--out", str(tmp_path / "r1")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has a depth view" in err[0] and "simvo generate --views color_left,depth" in err[0]
    assert not (tmp_path / "r1").exists()  # nothing written for bad input
    assert cli_main(["train", "--task", "flow", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "r2")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0]
    assert cli_main(["train", "--task", "flow", "--data", str(colour_only), "--freeze-encoder", "--out",
                     str(tmp_path / "r3")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--freeze-encoder" in err[0] and "--task vo" in err[0]


@pytest.mark.slow
def test_train_flow_cli_runs_resumes_and_exports(tmp_path, tiny_preset, one_torch_thread):
    """Two flights with depth: one epoch, then --resume to two; the export loads into a VO model's encoder
    and the validation EPE is logged per epoch."""
    data = tmp_path / "data"
    for k in range(3):
        write_flight(data / "Synth" / "sunny", k, num_frames=8, seed=k)
    out = tmp_path / "run"
    common = ["train", "--task", "flow", "--data", str(data), "--preset", str(tiny_preset), "--out", str(out),
              "--loader-workers", "0", "--quiet", "--batch-size", "4"]
    assert cli_main(common + ["--epochs", "1"]) == 0
    assert cli_main(common + ["--epochs", "1"]) != 0  # a run is there: --resume or another --out
    assert cli_main(common + ["--epochs", "2", "--resume"]) == 0
    doc = torch.load(out / "last.pt", weights_only=True)
    assert doc["epoch"] == 2 and [h["epoch"] for h in doc["history"]] == [1, 2]
    assert all(np.isfinite(h["val_epe_px"]) for h in doc["history"])
    # a second run at 128 px starts from the first run's weights
    small = tmp_path / "tiny128.yaml"
    small.write_text(tiny_preset.read_text().replace("64", "128"))
    assert cli_main(["train", "--task", "flow", "--data", str(data), "--preset", str(small), "--out", str(tmp_path / "r128"),
                     "--loader-workers", "0", "--quiet", "--batch-size", "4", "--epochs", "1",
                     "--init", str(out / "flownets_bn.pth.tar")]) == 0
    from simvo.models import build_model, load_preset

    vo = build_model("selfattention", load_preset(tiny_preset))
    report = load_flownet_encoder(vo, out / "flownets_bn.pth.tar")
    assert len([k for k in report.matched if k.startswith("encoder.")]) == len(vo.encoder.state_dict())


def test_the_shipped_flow_pretrained_flownets_reads_shifts_of_the_ci_ground():
    """model/ci/flownets_small_64px.pth.tar (the `--init` of the CI SelfAttentionVO, model/ci/README.md)
    through the same loader as a user's FlowNetPytorch file. On a 64 px crop of ci_small's ground texture
    shifted by whole pixels, its mean flow2 (input pixels) measured: static 0.013 / -0.002, 1 px right
    1.011 / -0.034, 1 px up -0.004 / -0.684 (vertical motion under-read: forward flights have little)."""
    import cv2

    from simvo.resources import data_dir
    from simvo.sim.textures import texture_assets
    from simvo.training.flow_trainer import load_flownets

    model, doc = load_flownets(data_dir("model") / "ci" / "flownets_small_64px.pth.tar")
    assert model.channel_multiplier == 0.25 and model.div_flow == 1.0 and doc["arch"] == "flownets_bn"
    norm = Normalization.from_dict(doc["normalization"])
    png = np.frombuffer(texture_assets()["textures/ground_detail.png"], np.uint8)
    tex = cv2.imdecode(png, cv2.IMREAD_COLOR)[:, :, ::-1]
    img = cv2.resize(tex[:288, :288], (72, 72), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    img = img * np.array([0.66, 0.80, 0.46], np.float32)  # the summer tint
    mean, std = np.array(norm.mean_rgb, np.float32), np.array(norm.std_rgb, np.float32)

    def mean_flow(dx, dy):
        a, b = img[4:68, 4:68], img[4 - dy:68 - dy, 4 - dx:68 - dx]  # content moved by (+dx, +dy)
        x = np.concatenate([(a - mean) / std, (b - mean) / std], 2).transpose(2, 0, 1)[None]
        with torch.no_grad():
            out = model(torch.from_numpy(np.ascontiguousarray(x)))
        flow2 = out[0] if isinstance(out, (tuple, list)) else out
        return flow2.mean(dim=(2, 3))[0].numpy() * model.div_flow

    assert np.abs(mean_flow(0, 0)).max() < 0.05
    np.testing.assert_allclose(mean_flow(1, 0), [1.0, 0.0], atol=0.1)
    up = mean_flow(0, -1)
    assert abs(up[0]) < 0.1 and -1.1 < up[1] < -0.5
