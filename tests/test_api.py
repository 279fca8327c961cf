"""The small public API: top-level names resolve lazily to the real functions."""

import subprocess
import sys

import pytest

import moveint


def test_import_moveint_does_not_import_torch():
    code = "import sys, moveint; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
    # nor do the CLI's data commands (seconds of torch import for a listing)
    code = ("import sys; from moveint.cli import main; main(['data', 'list']); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_top_level_train_and_evaluate(tmp_path):
    from moveint.evaluation.evaluate import evaluate
    from moveint.training.trainer import TrainConfig, train

    assert moveint.train is train and moveint.evaluate is evaluate
    assert moveint.TrainConfig is TrainConfig
    run = moveint.train("synthetic", tmp_path / "r", config=moveint.TrainConfig(epochs=1),
                        progress=False, tensorboard=False)
    result = moveint.evaluate(run, save=False)
    assert result.dataset == "synthetic" and len(result.scores) == 4
    assert {"train", "evaluate", "reproduce", "compare", "cross_validate"} <= set(dir(moveint))


def test_unknown_top_level_name():
    with pytest.raises(AttributeError, match="no attribute 'trian'"):
        moveint.trian  # noqa: B018


def test_python_dash_m_runs_the_cli():
    out = subprocess.run([sys.executable, "-m", "moveint", "data", "list"], check=True,
                         capture_output=True, text=True).stdout
    assert out.startswith("name") and "nuisi-pepper" in out


def test_cli_output_into_a_closed_pipe_is_not_an_error():
    # `moveint data list | head -1`: the reader exits early; no BrokenPipeError traceback.
    # The read end is closed before the CLI has started, so its first write hits a closed pipe.
    proc = subprocess.Popen([sys.executable, "-m", "moveint", "data", "list"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_cli_prints_moveint_warnings_like_its_errors():
    from moveint.cli import _format_warning
    from moveint.errors import DataChangedWarning

    assert _format_warning(DataChangedWarning("file changed"), DataChangedWarning, "x.py", 3) == \
        "moveint: warning: file changed\n"
    assert "UserWarning" in _format_warning(UserWarning("other"), UserWarning, "x.py", 3)
