"""The README's main job (``make demo``) trains, saves a loadable model and writes its plot."""

from pathlib import Path

import numpy as np
import pytest

from sb3_offppo import OffPolicyPPO
from sb3_offppo.quickstart import main


def test_quickstart_saves_model_and_learning_curve(tmp_path: Path) -> None:
    plot = main(["--env", "Pendulum-v1", "--timesteps", "2048", "--out", str(tmp_path)])
    assert plot == tmp_path / "learning_curve_Pendulum-v1.png"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 10_000
    model = OffPolicyPPO.load(tmp_path / "offppo_Pendulum-v1.zip")
    # the default --settings: the recommended reuse configuration
    assert model.num_timesteps == 2048 and (model.n_steps, model.batch_size, model.sampling) == (512, 48, "all")
    assert model.lr_adaptation == "tv" and model.buffer_size == 3 * 512
    action, _ = model.predict(np.zeros(3, dtype=np.float32), deterministic=True)
    assert action.shape == (1,)
    assert (tmp_path / "0.monitor.csv").read_text().count("\n") >= 2 + 2048 // 200 - 1  # header lines + episodes


def test_quickstart_paper_settings(tmp_path: Path) -> None:
    main(["--env", "Pendulum-v1", "--timesteps", "1024", "--settings", "paper", "--out", str(tmp_path)])
    model = OffPolicyPPO.load(tmp_path / "offppo_Pendulum-v1.zip")
    assert (model.n_steps, model.batch_size, model.lr_adaptation) == (1024, 32, None)


@pytest.mark.parametrize("timesteps", ["0", "-5", "many"])
def test_quickstart_refuses_timesteps_below_one(tmp_path: Path, timesteps: str, capsys: pytest.CaptureFixture[str]) -> None:
    # With no steps no update runs, and the summary it prints has nothing to show: argparse's error, before training.
    with pytest.raises(SystemExit) as exit_info:
        main(["--env", "Pendulum-v1", "--timesteps", timesteps, "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    assert f"--timesteps: must be an integer >= 1, got '{timesteps}'" in capsys.readouterr().err
    assert not (tmp_path / "offppo_Pendulum-v1.zip").exists()


def test_quickstart_refuses_an_unknown_env_before_its_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--env", "Hoper-v4", "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert "--env Hoper-v4: Environment `Hoper` doesn't exist. Did you mean: `Hopper`?" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
