"""Where independent cases run: the --scheduler option, a LocalCluster, errors."""

from __future__ import annotations

from functools import partial
from operator import mul
from pathlib import Path

import pytest

import fdident.parallel as parallel
from fdident.cli import main
from fdident.errors import ConfigError
from fdident.parallel import LOCAL, parse_scheduler, run_tasks, scheduler_session

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize(
    ("text", "expected"),
    [(None, None), ("", None), ("  ", None), ("local", LOCAL), ("LOCAL", LOCAL),
     ("tcp://127.0.0.1:8786", "tcp://127.0.0.1:8786"), ("tcp://rig-cluster", "tcp://rig-cluster"),
     ("tls://10.0.0.5:8786", "tls://10.0.0.5:8786"), ("tcp://[::1]:8786", "tcp://[::1]:8786")],
)  # fmt: skip
def test_scheduler_values_that_are_accepted(text, expected):
    assert parse_scheduler(text) == expected


@pytest.mark.parametrize(
    "text", ["8786", "127.0.0.1:8786", "udp://host:1", "tcp://", "tcp://host:0",
             "tcp://host:70000", "tcp://a b:1", "locale", "dask"],
)  # fmt: skip
def test_bad_scheduler_text_is_a_config_error_naming_the_option(text):
    with pytest.raises(ConfigError, match="--scheduler") as raised:
        parse_scheduler(text)
    assert repr(text.strip()) in str(raised.value)
    with pytest.raises(ConfigError):
        run_tasks(abs, [1, -2], workers=1, scheduler=text)


def test_bad_worker_counts_are_refused():
    for workers in (0, -1, 1.5):
        with pytest.raises(ConfigError, match="workers"):
            run_tasks(abs, [1], workers=workers)


def test_an_unreachable_scheduler_is_a_config_error(monkeypatch):
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        run_tasks(abs, [1, -2], scheduler="tcp://127.0.0.1:9")


def test_one_local_cluster_serves_several_calls_and_is_closed_after():
    triple = partial(mul, 3)
    with scheduler_session(LOCAL, workers=2) as client:
        info = client.scheduler_info()
        assert len(info["workers"]) == 2
        assert all(w["nthreads"] == 1 for w in info["workers"].values())
        first = run_tasks(triple, range(6), scheduler=client)
        second = run_tasks(triple, [7], scheduler=client)
    assert first == [0, 3, 6, 9, 12, 15] and second == [21]
    assert client.status == "closed"
    assert run_tasks(triple, range(6), workers=1) == first  # serially, the same


def test_a_local_cluster_starts_quietly_while_port_8787_is_taken():
    """Dask's default HTTP port held (by another cluster, a notebook's dashboard): the local
    cluster starts without the warning that pytest turns into an error."""
    import socket

    with socket.socket() as held:
        try:
            held.bind(("", 8787))
            held.listen()
        except OSError:
            pass  # taken already: the case under test
        with scheduler_session(LOCAL, workers=1) as client:
            assert run_tasks(partial(mul, 2), [4], scheduler=client) == [8]


@pytest.mark.parametrize(
    "command",
    [["qcm", "--params", str(CONFIGS / "paper_tab1.yaml")],
     ["fit", str(CONFIGS.parent / "measurements" / "example-fd-damper"), "--params",
      str(CONFIGS / "example_fit_start.yaml"), "--free", "A_PVO", "--multistart", "2"]],
)  # fmt: skip
def test_cli_bad_scheduler_exits_2_and_writes_nothing(command, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*command, "--out", str(out), "--scheduler", "cluster:8786", "--quiet"]) == 2
    assert not out.exists()
    assert "--scheduler" in capsys.readouterr().err
