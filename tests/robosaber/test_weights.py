"""Model files are loaded weights-only: a crafted pickle runs no code and is refused naming the file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from robosaber.errors import InputError

REPO = Path(__file__).resolve().parents[2]


class _Payload:
    """Unpickling this calls ``exec``, which creates ``marker``: what a hostile model file would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').write('pwned')",))


def _crafted(path: Path, marker: Path, **blob) -> Path:
    torch.save({**blob, "payload": _Payload(marker)}, path)
    return path


@pytest.fixture()
def marker(tmp_path) -> Path:
    return tmp_path / "code-ran"


def test_shipped_models_load_weights_only():
    from robosaber.generator import load_generator
    from robosaber.tracker.policy import ActorCritic
    from robosaber.weights import load_weights

    assert {"model", "config", "step"} <= set(load_weights(REPO / "models" / "generator" / "generator.pt"))
    assert {"policy_cfg", "state_dict"} <= set(load_weights(REPO / "models" / "tracker" / "policy.pt"))
    assert load_generator(REPO / "models" / "generator" / "generator.pt") is not None
    assert ActorCritic.load(REPO / "models" / "tracker" / "policy.pt") is not None


def test_a_crafted_policy_or_generator_file_runs_no_code(tmp_path, marker):
    from robosaber.generator import load_generator
    from robosaber.tracker.policy import ActorCritic

    policy = _crafted(tmp_path / "policy.pt", marker, policy_cfg={}, state_dict={})
    with pytest.raises(InputError, match="refused.*weights-only") as err:
        ActorCritic.load(policy)
    assert str(policy) in str(err.value) and "exec" in str(err.value)
    generator = _crafted(tmp_path / "generator.pt", marker, config={}, model={})
    with pytest.raises(InputError, match="refused"):
        load_generator(generator)
    assert not marker.exists()


def test_crafted_checkpoints_in_a_lake_are_not_resumed(tmp_path, marker):
    """`train_generator` and `train_tracker` resume by default from checkpoints under the lake."""
    from robosaber.generator.config import tiny
    from robosaber.generator.train import train as train_generator
    from robosaber.tracker.policy import PolicyConfig
    from robosaber.tracker.train import PPOConfig
    from robosaber.tracker.train import train as train_tracker

    gen_dir = tmp_path / "generator"
    gen_dir.mkdir()
    cfg = tiny()
    cfg.save(gen_dir / "config.json")
    _crafted(gen_dir / "step_00000005.pt", marker, model={}, step=5)
    with pytest.raises(InputError, match="refused"):
        train_generator(cfg, [], checkpoint_dir=gen_dir, max_steps=10)
    trk_dir = tmp_path / "tracker"
    trk_dir.mkdir()
    _crafted(trk_dir / "ckpt_latest.pt", marker, policy={}, iteration=1)
    from robosaber.tracker.motions import swing_motions

    ppo = PPOConfig(nworld=1, iterations=1, horizon=2, epochs=1, minibatches=1, policy=PolicyConfig(hidden=(8,)))
    with pytest.raises(InputError, match="refused"):
        train_tracker(swing_motions(1, duration_s=1.0), ppo, trk_dir, log=lambda s: None)
    assert not marker.exists()


def test_track_refuses_a_crafted_model_file_clearly(tmp_path, marker):
    from robosaber.formats.bsor import write_bsor
    from robosaber.synthetic.recording import make_synthetic_recording

    rec = tmp_path / "rec.bsor"
    rec.write_bytes(write_bsor(make_synthetic_recording(n_frames=300)))
    model = _crafted(tmp_path / "evil.pt", marker, policy_cfg={}, state_dict={})
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run([sys.executable, "-c", "from pipeline.cli import main; main()", "track", str(rec),
                          "--model", str(model), "--seconds", "1"], env=env, capture_output=True, text=True, timeout=300,
                         check=False)
    text = res.stdout + res.stderr
    assert res.returncode == 2, text
    assert "error:" in text and "evil.pt" in text and "refused" in text and "Traceback" not in text
    assert not marker.exists()
