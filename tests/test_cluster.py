"""Reaching a Dask scheduler: an address nobody answers at is a clear, prompt error (exit 69), a bad one a usage error."""

from __future__ import annotations

import socket

import pytest

from usdface.cluster import dask_client
from usdface.errors import OptionError, ServiceUnavailableError
from usdface.pipeline import ShotOptions, speak


@pytest.fixture
def refused_port():
    """A loopback port bound by this test and never listened on: every connection to it is refused."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        yield sock.getsockname()[1]


def test_a_scheduler_nobody_answers_at_is_unavailable(refused_port):
    pytest.importorskip("distributed")
    with pytest.raises(ServiceUnavailableError, match="cannot reach the Dask scheduler") as caught:
        dask_client(f"tcp://127.0.0.1:{refused_port}")
    assert caught.value.exit_code == 69


@pytest.mark.parametrize("address", ["nonsense", "tcp://host", "tcp://127.0.0.1:99999", "inproc://nothing", "foo://x:1"])
def test_an_address_that_is_not_a_scheduler_address_is_an_option_error(address):
    pytest.importorskip("distributed")
    with pytest.raises(OptionError, match="--scheduler"):
        dask_client(address)


@pytest.mark.slow
def test_render_and_batch_on_an_unreachable_scheduler_exit_69(refused_port, run_cli, tmp_path):
    pytest.importorskip("distributed")
    shot = speak("Hi.", tmp_path / "shot", options=ShotOptions(seed=1))
    scheduler = f"tcp://127.0.0.1:{refused_port}"
    rendered = run_cli("render", str(shot), "-o", str(tmp_path / "render"), "--frames", "0", "--res", "8x8", "--spp", "1",
                       "--no-denoise", "--scheduler", scheduler, check=False)
    assert rendered.returncode == 69, rendered.stderr
    assert "cannot reach the Dask scheduler" in rendered.stderr and "Traceback" not in rendered.stderr
    manifest = tmp_path / "lines.csv"
    manifest.write_text("name,text\na,Yes.\n")
    batch = run_cli("batch", str(manifest), "-o", str(tmp_path / "out"), "--scheduler", scheduler, check=False)
    assert batch.returncode == 69, batch.stderr
    assert "cannot reach the Dask scheduler" in batch.stderr
