"""lasthd train on tiny exported datasets: the loss falls, a resumed run ends with exactly the
parameters of an uninterrupted one, the CLI's errors, and DDP with two gloo processes."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lasthd import checkpoint  # noqa: E402
from lasthd.cli import main as lasthd_main  # noqa: E402
from lasthd.config import TrainConfig, tiny  # noqa: E402
from lasthd.data import targets_format as tf  # noqa: E402
from lasthd.data.dataset import ExportedDataset  # noqa: E402
from lasthd.data.mixture import DatasetSource, Mixture, resolve_spaces  # noqa: E402
from lasthd.model.policy import LaSTHD  # noqa: E402
from lasthd.model.tokenizer import ByteTokenizer  # noqa: E402
from lasthd.train import TrainError, TrainOptions, lr_factor, train  # noqa: E402
from tests.bus_fixtures import free_port  # noqa: E402
from tests.lasthd_fixtures import make_dataset, one_torch_thread  # noqa: E402

_threads = pytest.fixture(autouse=True, scope="module")(one_torch_thread)
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A 14-D robot dataset with latent targets (a fixed projection of each frame's action,
    so they are learnable) and a 54-D hand dataset."""
    root = tmp_path_factory.mktemp("lasthd_train")
    robot = make_dataset(root / "robot", episodes=3, length=16, action_dim=14)
    hand = make_dataset(root / "hand", episodes=1, length=12, action_dim=54, seed=2, prefix="h")
    ds = ExportedDataset(robot, tiny().model, ByteTokenizer(), latents=None)
    proj = np.random.default_rng(5).standard_normal((14, 4 * 64)).astype(np.float32)
    targets = np.zeros((ds.num_frames, 4, 64), np.float32)
    targets[ds.global_index] = (ds.action @ proj).reshape(-1, 4, 64) + 0.5
    (root / "wm.pt").write_bytes(b"world model checkpoint")
    tf.write_targets(robot, targets, np.ones(ds.num_frames, bool), root / "wm.pt")
    return robot, hand


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _cfg(steps=30, **kw):
    c = tiny()
    return dataclasses.replace(c, train=dataclasses.replace(
        TrainConfig(), steps=steps, batch_size=8, lr=2e-3, warmup_steps=3, log_every=1,
        checkpoint_every=1000, **kw))  # fmt: skip


def test_lr_warms_up_then_decays_by_a_cosine():
    f = [lr_factor(s, 10, 110, 0.1) for s in range(111)]
    assert f[0] == pytest.approx(0.1) and f[9] == pytest.approx(1.0)
    assert f[10] == pytest.approx(1.0) and f[60] == pytest.approx(0.55)
    assert f[110] == pytest.approx(0.1) and all(a >= b for a, b in itertools.pairwise(f[10:]))


def _fixed_eval_loss(model, robot):
    """Loss on one fixed batch with fixed noise and flow time (so it measures the model)."""
    cfg = model.cfg
    ds = ExportedDataset(robot, cfg, ByteTokenizer())
    mix = Mixture([ds], [1.0], resolve_spaces([ds], None, 8))
    batch = {k: v for k, v in mix.batch(10_000, 16, seed=99).items() if torch.is_tensor(v)}
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(batch["actions"].shape, generator=g)
    tau = torch.rand(16, generator=g) * 0.8 + 0.1
    with torch.no_grad():
        out = model.eval()(batch, noise=noise, tau=tau)
    return float(out["action_loss"]), float(out["latent_loss"])


def test_training_lowers_the_loss_and_writes_metrics(data, tmp_path):
    robot, hand = data
    cfg = _cfg(steps=30)
    torch.manual_seed(cfg.train.seed)  # train() builds its model from this seed
    before = _fixed_eval_loss(LaSTHD(cfg.model), robot)
    out = tmp_path / "run"
    summary = train(
        cfg,
        TrainOptions(
            out, [DatasetSource(str(robot), 3.0), DatasetSource(str(hand), 1.0)], progress=False
        ),
    )
    model, saved_cfg, spaces, ckpt = checkpoint.load_policy(summary["checkpoint"])
    after = _fixed_eval_loss(model, robot)
    assert after[0] < 0.9 * before[0], (before, after)  # action flow-matching loss
    assert after[1] < 0.5 * before[1], (before, after)  # latent cosine loss
    assert saved_cfg == cfg and [s.action_dim for s in spaces] == [14, 54]
    assert ckpt["step"] == 30 and ckpt["datasets"][1]["weight"] == 1.0
    rows = _rows(out / "metrics.csv")
    assert [int(r["step"]) for r in rows] == list(range(1, 31))
    assert float(rows[0]["lr"]) == pytest.approx(2e-3 / 3)
    assert all(float(r["grad_norm"]) > 0 and float(r["latent_loss"]) > 0 for r in rows)
    assert any(p.name.startswith("events.out.tfevents") for p in (out / "tb").iterdir())


def test_resume_reaches_exactly_the_uninterrupted_parameters(data, tmp_path):
    robot, hand = data
    cfg = _cfg(steps=6)
    sources = [DatasetSource(str(robot), 1.0), DatasetSource(str(hand), 1.0)]
    straight = train(cfg, TrainOptions(tmp_path / "a", sources, progress=False))
    train(cfg, TrainOptions(tmp_path / "b", sources, progress=False, stop_at=3))
    assert checkpoint.load(tmp_path / "b")["step"] == 3
    resumed = train(cfg, TrainOptions(tmp_path / "b", sources, progress=False, resume=True))
    a, b = checkpoint.load(straight["checkpoint"]), checkpoint.load(resumed["checkpoint"])
    assert a["step"] == b["step"] == 6
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    rows_a, rows_b = _rows(tmp_path / "a/metrics.csv"), _rows(tmp_path / "b/metrics.csv")
    assert [r["loss"] for r in rows_a] == [r["loss"] for r in rows_b]
    with pytest.raises(TrainError, match="already at step 6 of 6"):
        train(cfg, TrainOptions(tmp_path / "b", sources, progress=False, resume=True))


def _run_cli(capsys, *argv):
    rc = lasthd_main(["train", *map(str, argv)])
    return rc, capsys.readouterr()


def test_cli_errors_are_one_line(data, tmp_path, capsys):
    robot, hand = data
    out = tmp_path / "cli"
    rc, cap = _run_cli(capsys, robot, "--out", out, "--steps", 2, "--no-progress",
                       "--no-tensorboard", "--batch-size", 2)  # fmt: skip
    assert rc == 0 and '"step": 2' in cap.out
    # resuming with a dataset in an action space the checkpoint does not know
    rc, cap = _run_cli(capsys, robot, hand, "--out", out, "--steps", 4, "--resume",
                       "--no-progress")  # fmt: skip
    assert rc == 1 and "action space mismatch: 54-D action" in cap.err
    assert len(cap.err.strip().splitlines()) == 1
    # fine-tuning from it with a different model config is refused
    rc, cap = _run_cli(capsys, hand, "--out", tmp_path / "ft", "--init", out, "--steps", 1,
                       "--no-progress", "--n-lat", "2")  # fmt: skip
    assert rc == 1 and "model config differs" in cap.err
    rc, cap = _run_cli(capsys, tmp_path / "nowhere", "--out", tmp_path / "x", "--no-progress")
    assert rc == 1 and "no such dataset folder" in cap.err
    rc, cap = _run_cli(capsys, robot, "--out", tmp_path / "y", "--resume", "--no-progress")
    assert rc == 1 and "nothing to resume" in cap.err
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    rc, cap = _run_cli(capsys, robot, "--out", tmp_path / "z", "--init", tmp_path / "bad.pt")
    assert rc == 1 and "unreadable checkpoint" in cap.err
    for bad in (["--steps", "0"], ["--lr", "-1"], [f"{robot}:-2"], ["--preset", "huge"]):
        with pytest.raises(SystemExit) as e:
            lasthd_main(["train", str(robot), "--out", str(tmp_path / "w"), *bad])
        assert e.value.code == 2


def _torchrun_train(robot, out, *extra):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
           "--master-port", str(free_port()), "-m", "lasthd.cli", "train", str(robot),
           "--out", str(out), "--steps", "3", "--batch-size", "2", "--no-progress",
           "--no-tensorboard", "--threads", "1", *extra]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return checkpoint.load(out)


def test_ddp_and_fsdp_under_torchrun_train_the_same_model(data, tmp_path):
    """Two gloo processes on CPU. DDP: one RNG state per rank, metrics from rank 0. FSDP
    (fully_shard) gathers a full checkpoint equal to DDP's: the same initial weights on every
    rank (a rank-dependent init would stitch shards of different models together) and the
    same averaged gradients."""
    robot, _ = data
    ddp = _torchrun_train(robot, tmp_path / "ddp")
    assert ddp["step"] == 3 and len(ddp["rng"]) == 2  # one RNG state per rank
    rows = _rows(tmp_path / "ddp" / "metrics.csv")
    assert len(rows) == 3 and float(rows[0]["samples_per_s"]) > 0
    fsdp = _torchrun_train(robot, tmp_path / "fsdp", "--sharding", "fsdp")
    assert fsdp["step"] == ddp["step"] == 3
    assert checkpoint.config_of(fsdp).train.sharding == "fsdp"
    assert set(fsdp["model"]) == set(ddp["model"])
    for name, value in ddp["model"].items():
        torch.testing.assert_close(fsdp["model"][name], value, rtol=1e-5, atol=1e-6, msg=name)
    # and it trained: the weights moved from their (seeded) initial values
    torch.manual_seed(checkpoint.config_of(fsdp).train.seed)
    init = LaSTHD(checkpoint.config_of(fsdp).model).state_dict()
    moved = [n for n, v in init.items() if v.is_floating_point() and
             not torch.equal(v, fsdp["model"][n])]  # fmt: skip
    assert len(moved) > len(init) // 2
    # the FSDP checkpoint loads into a plain single-process model
    LaSTHD(checkpoint.config_of(fsdp).model).load_state_dict(fsdp["model"])


def test_sigterm_checkpoints_the_last_step_and_resume_stays_exact(data, tmp_path):
    import signal
    import time

    robot, _ = data
    out = tmp_path / "sig"
    cmd = [sys.executable, "-m", "lasthd.cli", "train", str(robot), "--out", str(out),
           "--steps", "100000", "--batch-size", "4", "--lr", "2e-3", "--warmup", "3",
           "--checkpoint-every", "100000", "--no-progress", "--no-tensorboard",
           "--threads", "1"]  # fmt: skip
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    try:
        # a loaded machine can take a minute or more to import torch and start training
        deadline = time.monotonic() + 240
        started = False
        while time.monotonic() < deadline and p.poll() is None and not started:
            started = (out / "metrics.csv").is_file() and len(_rows(out / "metrics.csv")) >= 3
            time.sleep(0.05)
        assert started, "lasthd train wrote no 3 metric rows (it must be training when stopped)"
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    assert "interrupted; saved" in err and "Traceback" not in err
    k = checkpoint.load(out)["step"]
    assert k >= 3 and len(_rows(out / "metrics.csv")) == k
    cfg = dataclasses.replace(tiny(), train=dataclasses.replace(
        TrainConfig(), steps=100000, batch_size=4, lr=2e-3, warmup_steps=3,
        checkpoint_every=100000))  # fmt: skip
    src = [DatasetSource(str(robot))]
    resumed = train(cfg, TrainOptions(out, src, resume=True, stop_at=k + 2, progress=False,
                                      tensorboard=False))  # fmt: skip
    straight = train(cfg, TrainOptions(tmp_path / "straight", src, stop_at=k + 2,
                                       progress=False, tensorboard=False))  # fmt: skip
    a, b = checkpoint.load(resumed["checkpoint"]), checkpoint.load(straight["checkpoint"])
    for name, v in a["model"].items():
        assert torch.equal(v, b["model"][name]), name
