"""Tests of livedance.train.config: TOML configs validate into dataclasses, errors name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from livedance.errors import ConfigError
from livedance.model.network import ARCHS
from livedance.train.config import RunConfig, TrainConfig, load_config, parse_config

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_values_land_in_the_dataclasses(tmp_path: Path) -> None:
    run = load_config(
        write(
            tmp_path,
            '[model]\narch = "am"\nlookback = 9\n[train]\nepochs = 3\nlr = 1\nnoise = 0.1\n',
        )
    )
    assert run.model == {"arch": "am", "lookback": 9}
    assert run.train == TrainConfig(epochs=3, lr=1.0, noise=0.1)
    assert isinstance(run.train.lr, float)
    mc = run.model_config(n_features=28, pose_dim=73)
    assert (mc.arch, mc.lookback, mc.n_features, mc.pose_dim, mc.hidden) == ("am", 9, 28, 73, 128)
    assert run.model_config(28, 73, arch="lstm").arch == "lstm"
    with pytest.raises(ConfigError, match="lookback 9 is too short"):
        run.model_config(28, 73, arch="cnn")


def test_empty_file_gives_defaults(tmp_path: Path) -> None:
    assert load_config(write(tmp_path, "")) == RunConfig()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[model]\nlayers = 3\n", "unknown key 'layers'"),
        ("[train]\nepoch = 3\n", "unknown key 'epoch'"),
        ("[optim]\nlr = 0.1\n", r"unknown table \[optim\]"),
        ('[train]\nepochs = "ten"\n', "epochs must be of type int, not str"),
        ("[train]\nepochs = 2.5\n", "epochs must be of type int, not float"),
        ("[train]\nbatch_size = true\n", "batch_size must be of type int, not bool"),
        ('[train]\nlr = "fast"\n', "lr must be of type float, not str"),
        ("[model]\nhidden = 1.5\n", "hidden must be of type int"),
        ("[model]\narch = 5\n", "arch must be of type str"),
        ('[model]\narch = "gru"\n', "unknown arch 'gru'"),
        ("[model]\npose_dim = 5\n", "unknown key 'pose_dim'"),
        ("[train]\nlr = -1.0\n", "lr must be positive"),
        ("[train]\nepochs = 0\n", "epochs must be at least 1"),
        ("[train]\nval_fraction = 0.6\ntest_fraction = 0.5\n", "sum below 1"),
        ("model = 3\n", "model must be a table"),
        ("[train\n", "not valid TOML"),
        ("[train]\ngenre_stretch = [0.8, -1.0]\n", "genre_stretch must be a list of positive"),
        ('[train]\ngenre_stretch = "fast"\n', "genre_stretch must be a list of positive"),
        ("[train]\ngenre_prior = 1.5\n", "genre_prior must be in 0..1, not 1.5"),
        ("[train]\ngenre_prior = -0.25\n", "genre_prior must be in 0..1"),
        ("[train]\nlevel_db = -6.0\n", "level_db must be in 0..60 dB, not -6.0"),
        ("[train]\nlevel_db = nan\n", "level_db must be a finite number, not nan"),
        ("[train]\nlevel_db = 6.0\ncarry_chunks = 2\n", "level_db and train.carry_chunks"),
        ('[train]\ngenre_level_free = "yes"\n', "genre_level_free must be of type bool"),
        ("[train]\ngenre_fit_from = 0\n", "genre_fit_from must be 1..2500 frames, not 0"),
        ("[train]\ngenre_fit_from = 4.5\n", "genre_fit_from must be of type int"),
        ("[train]\ngenre_fresh_starts = -1.0\n", "genre_fresh_starts must be 0 \\(off\\) or more"),
        ("[train]\ngenre_fresh_starts = 0.5\n", "genre_fresh_starts must be at least 1 s apart"),
        ("[train]\ngenre_stretch_all = true\n", "genre_stretch_all needs train.genre_stretch"),
        ('[train]\ngenre_stretch_all = "yes"\n', "genre_stretch_all must be of type bool"),
    ],
)
def test_bad_configs_name_the_problem(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=message) as err:
        load_config(path)
    assert str(path) in str(err.value)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_parse_config_without_a_file() -> None:
    assert parse_config({"train": {"seed": 4}}).train.seed == 4


@pytest.mark.parametrize("arch", ARCHS)
def test_every_arch_has_a_shipped_config_that_validates(arch: str) -> None:
    run = load_config(CONFIGS / f"{arch}.toml")
    assert run.model.get("arch") == arch
    assert run.model_config(28, 73).arch == arch
