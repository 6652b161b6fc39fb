"""The project-wide checkpoint format: round trip, no code execution, clear errors."""

import os
from types import SimpleNamespace

import pytest
import torch

from hamcheck.errors import InputError
from hamcheck.nn.checkpoint import load_checkpoint, save_checkpoint
from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN
from hamcheck.train.hnn import load_hnn

ARM = SimpleNamespace(name="2dof", sha256="a" * 64)


def _save_hnn(path, arm=ARM, kind="hnn"):
    torch.manual_seed(0)
    arch = HNNArchitecture(dof=2, width=8, depth=2)
    m = SeparableHNN(arch)
    with torch.no_grad():
        m.q_std.fill_(0.5)
        m.energy_scale.fill_(3.0)
    cfg = {"arm": {"name": arm.name, "sha256": arm.sha256}, "architecture": arch.to_dict()}
    save_checkpoint(path, kind, cfg, m.state_dict(), {"state": {}, "param_groups": []})
    return m


def test_round_trip_bit_identical(tmp_path):
    path = tmp_path / "m.pt"
    m = _save_hnn(path)
    loaded, ckpt = load_hnn(path, arm=ARM)
    assert ckpt.kind == "hnn" and ckpt.config["arm"]["name"] == "2dof"
    q, p = torch.randn(50, 2), torch.randn(50, 2)
    assert torch.equal(loaded(q, p), m.eval()(q, p))
    for k, v in m.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v)
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write cleaned up


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_corrupted_file_is_an_input_error(tmp_path, damage):
    path = tmp_path / "m.pt"
    _save_hnn(path)
    data = path.read_bytes()
    path.write_bytes(
        {"truncate": data[: len(data) // 2], "garbage": os.urandom(300), "empty": b""}[damage]
    )
    with pytest.raises(InputError, match="not a readable hamcheck checkpoint"):
        load_checkpoint(path)


def test_other_kind_other_arm_and_foreign_files(tmp_path):
    path = tmp_path / "m.pt"
    _save_hnn(path, kind="dpf")
    with pytest.raises(InputError, match="is a 'dpf' checkpoint, expected a 'hnn'"):
        load_hnn(path)
    _save_hnn(path)
    with pytest.raises(InputError, match="trained on arm '2dof', not '3dof'"):
        load_checkpoint(path, arm=SimpleNamespace(name="3dof", sha256="b" * 64))
    with pytest.raises(InputError, match="different '2dof' model"):
        load_checkpoint(path, arm=SimpleNamespace(name="2dof", sha256="b" * 64))
    load_checkpoint(path, arm="2dof")  # a bare name is checked by name only
    torch.save({"weights": torch.zeros(3)}, tmp_path / "plain.pt")
    with pytest.raises(InputError, match="not a hamcheck checkpoint"):
        load_checkpoint(tmp_path / "plain.pt")
    with pytest.raises(InputError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")


class _Exploit:
    def __reduce__(self):
        return (os.system, (f"touch {_Exploit.marker}",))


def test_loading_never_executes_code(tmp_path):
    marker = tmp_path / "pwned"
    _Exploit.marker = marker
    path = tmp_path / "evil.pt"
    torch.save({"format": "hamcheck-checkpoint", "version": 1, "x": _Exploit()}, path)
    with pytest.raises(InputError, match="not a readable hamcheck checkpoint"):
        load_checkpoint(path)
    assert not marker.exists()


def test_written_with_ordinary_permissions(tmp_path):
    path = tmp_path / "m.pt"
    _save_hnn(path)
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def _raw_pickles(tmp_path):
    """Files torch's safe loader refuses after warning about their pickle protocol."""
    import pickle

    raw = tmp_path / "raw.pt"  # pickle.dump, not torch.save
    raw.write_bytes(pickle.dumps({"weights": [1.0, 2.0]}, protocol=4))
    saved = tmp_path / "protocol4.pt"
    torch.save({"weights": SimpleNamespace(x=1)}, saved, pickle_protocol=4)
    return [raw, saved]


def test_a_raw_pickle_is_refused_without_torch_warnings(tmp_path):
    import warnings

    for path in _raw_pickles(tmp_path):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with pytest.raises(InputError, match="not a readable hamcheck checkpoint"):
                load_checkpoint(path)
        assert [str(w.message) for w in caught] == [], path


def test_cli_a_raw_pickle_checkpoint_is_one_line(cli, tmp_path):
    raw = _raw_pickles(tmp_path)[0]
    proc = cli("eval", "--generator", "dpf", "--guidance", "none", "--checkpoint", raw, "--n", "1",
               "--lengths", "10", "--out", tmp_path / "run", "--no-figures", "--quiet")  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.startswith("hamcheck: error: ") and proc.stderr.count("\n") == 1, proc.stderr
    assert "not a readable hamcheck checkpoint" in proc.stderr and "Warning" not in proc.stderr
