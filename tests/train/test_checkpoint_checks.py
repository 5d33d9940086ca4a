"""Checkpoints holding what no run writes are refused by name (complex or non-finite tensors,
impossible counters), and the small output messages name their path (a dangling symbolic link
as --out, a full disk)."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest
import torch
import yaml

from marl_aris.cli import main
from marl_aris.cli import train as train_cli
from marl_aris.errors import CheckpointError
from marl_aris.run_dir import CHECKPOINT_NAME
from marl_aris.train.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"
TINY = {
    "scenario.ris_elements": 4,
    "scenario.slots": 20,
    "train.rollout_slots": 10,
    "train.num_envs": 2,
    "train.episodes": 4,
    "train.epochs": 1,
    "train.minibatch_size": 16,
}


def _tiny_yaml(folder: Path) -> Path:
    data = yaml.safe_load(PAPER.read_text()) or {}
    for key, value in TINY.items():
        section, name = key.split(".")
        data.setdefault(section, {})[name] = value
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    folder = tmp_path_factory.mktemp("trained")
    config = _tiny_yaml(folder)
    assert main(["train", str(config), "--out", str(folder / "run"), "--no-progress", "--device", "cpu"]) == 0
    return config, folder / "run"


def _first_weight(data: dict) -> tuple[str, str]:
    actor = next(iter(data["model"]["actors"]))
    name = next(k for k, v in data["model"]["actors"][actor].items() if v.is_floating_point())
    return actor, name


def _nan_weight(data):
    actor, name = _first_weight(data)
    data["model"]["actors"][actor][name].view(-1)[0] = float("nan")
    return f"model.actors.{actor}.{name} holds NaN or infinite values"


def _complex_weight(data):
    actor, name = _first_weight(data)
    w = data["model"]["actors"][actor][name]
    data["model"]["actors"][actor][name] = torch.complex(w, torch.ones_like(w))
    return f"model.actors.{actor}.{name} is complex"


def _inf_in_optimizer(data):
    state = data["optimizer"]["state"][0]
    key = next(k for k, v in state.items() if v.is_floating_point() and v.dim() > 0)
    state[key][0] = float("inf")
    return f"optimizer.state.0.{key} holds NaN or infinite values"


def _negative_episodes(data):
    data["progress"]["episodes"] = -2
    return "progress.episodes is -2; it must be an integer in 0..4 (train.episodes)"


def _too_many_episodes(data):
    data["progress"]["episodes"] = 5
    return "progress.episodes is 5"


def _float_updates(data):
    data["progress"]["updates"] = 2.5
    return "progress.updates is 2.5"


def _nan_wall_time(data):
    data["progress"]["wall_s"] = float("nan")
    return "progress.wall_s is nan"


def _alias_bomb_in_config(data):
    node = ["x"] * 10
    for _ in range(9):  # one list shared ten times per level: 10^9 leaves, a few hundred bytes
        node = [node] * 10
    data["config"]["scenario"]["obstacles"] = node
    return "its config is refused: more than 100,000 values once its aliases are expanded"


def _self_containing_config(data):
    loop = []
    loop.append(loop)
    data["config"]["scenario"]["obstacles"] = loop
    return "its config is refused: an alias refers to a collection that contains it"


def _negative_variance(data):
    stats = data["normalizers"]["obs"]["joint"]
    stats["var"] = -stats["var"]
    return "normalizers.obs.joint.var holds negative values"


def _negative_count(data):
    data["normalizers"]["obs"]["joint"]["count"] = -3.0
    return "normalizers.obs.joint.count is -3.0; it must be a number > 0"


@pytest.mark.parametrize(
    "damage",
    [
        _nan_weight,
        _complex_weight,
        _inf_in_optimizer,
        _negative_episodes,
        _too_many_episodes,
        _float_updates,
        _nan_wall_time,
        _alias_bomb_in_config,
        _self_containing_config,
        _negative_variance,
        _negative_count,
    ],
)
def test_a_damaged_checkpoint_is_refused_by_name(trained, tmp_path, capsys, damage):
    config, run = trained
    data = torch.load(run / CHECKPOINT_NAME, weights_only=True)
    says = damage(data)
    copy = tmp_path / "run"
    copy.mkdir()
    for name in ("config.yaml", "metrics.csv", "updates.csv"):
        (copy / name).write_bytes((run / name).read_bytes())
    torch.save(data, copy / CHECKPOINT_NAME)
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(copy / CHECKPOINT_NAME)
    assert says in str(err.value) and str(copy / CHECKPOINT_NAME) in str(err.value)
    capsys.readouterr()
    for argv in (
        ["evaluate", str(copy), "--policy", "checkpoint", "--episodes", "1"],
        ["train", str(config), "--out", str(copy), "--resume", "--no-progress"],
    ):
        assert main(argv) == 2
        err_line = capsys.readouterr().err
        assert err_line.count("\n") == 1 and says in err_line, err_line
    assert (copy / "metrics.csv").read_bytes() == (run / "metrics.csv").read_bytes()


def test_a_dangling_symlink_as_out_names_the_link_and_its_target(tmp_path, capsys):
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "gone" / "run")
    for argv in (
        ["train", str(PAPER), "--out", str(link)],
        ["train", str(PAPER), "--out", str(link / "sub")],
        ["record", str(PAPER), "--policy", "random", "--out", str(link) + ".rrd"],
    ):
        if argv[0] == "record":
            Path(argv[-1]).symlink_to(tmp_path / "gone.rrd")
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "is a symbolic link to" in err and "which does not exist" in err, err
        assert "File exists" not in err
    assert not (tmp_path / "gone").exists()


def test_a_full_disk_during_training_names_the_run_folder(trained, tmp_path, monkeypatch, capsys):
    config, _ = trained

    class FullDisk:
        def on_episode(self, row):
            raise OSError(errno.ENOSPC, "No space left on device")  # as a CSV write raises it

    monkeypatch.setattr(train_cli, "build_callbacks", lambda args, cfg, out: [FullDisk()])
    out = tmp_path / "run"
    assert main(["train", str(config), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err == f"marl-aris train: error: {out}: No space left on device\n"


def test_the_value_checks_visit_a_shared_or_self_containing_container_once():
    from marl_aris.train.checkpoint import check_values

    node = [torch.zeros(1)] * 10
    for _ in range(12):  # 10^13 leaves if expanded
        node = [node] * 10
    loop: list = [torch.zeros(1)]
    loop.append(loop)
    check_values({"rng": node, "other": loop}, "x.pt")  # returns at once
    node[0][0][0][0][0][0][0][0][0][0][0][0][0] = torch.tensor([float("nan")])
    with pytest.raises(CheckpointError, match="holds NaN"):
        check_values({"rng": node}, "x.pt")
