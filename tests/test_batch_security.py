"""The batch's Dask LocalCluster listens on the loopback interface only and speaks TLS.

Issue 17 (Security): a Dask scheduler runs the pickled code it is sent, as the user who started
its workers; the cluster a batch starts must not be reachable from the network, and with
``cryptography`` installed not by another local user either (mutual TLS, temporary certs).
"""

from __future__ import annotations

from collections.abc import Iterator
from urllib.parse import urlsplit

import pytest

from gearbench.batch import executors
from gearbench.batch.executors import ExecutorSpec, is_loopback_address, open_pool


def _hosts(pool: executors.Pool) -> Iterator[tuple[str, str]]:
    """(what, address) of the scheduler, every worker and every nanny of the pool's cluster."""
    client = pool.executor._client  # type: ignore[attr-defined]
    info = client.scheduler_info()
    yield "scheduler", info["address"]
    for addr, w in info["workers"].items():
        yield "worker", addr
        yield "nanny", w["nanny"]


def _square(x: int) -> int:
    return x * x


def _profiling_on() -> bool:
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


def _tick_ms() -> float:
    """The worker's event-loop tick interval (ms), as its server reads it."""
    import dask
    from dask.utils import parse_timedelta

    return 1e3 * parse_timedelta(dask.config.get("distributed.admin.tick.interval"))


def _monitor_periods_s() -> tuple[float, float]:
    """The worker's memory-monitor and system-monitor periods (s), as its server runs them."""
    from distributed import get_worker

    w = get_worker()
    return (
        float(w.memory_manager.memory_monitor_interval),
        w.periodic_callbacks["monitor"].callback_time / 1e3,
    )


def _check_loopback_cluster(expect_protocol: str) -> None:
    with open_pool(ExecutorSpec(kind="dask", workers=1)) as pool:
        assert pool.scheduler_address is not None
        assert pool.scheduler_address.startswith(f"{expect_protocol}127.0.0.1:")
        seen = dict.fromkeys(("scheduler", "worker", "nanny"), 0)
        for what, addr in _hosts(pool):
            parts = urlsplit(addr)
            assert f"{parts.scheme}://" == expect_protocol, (what, addr)
            assert parts.hostname == "127.0.0.1", (what, addr)
            seen[what] += 1
        assert seen == {"scheduler": 1, "worker": 1, "nanny": 1}
        # every socket the cluster listens on (comms and Dask's HTTP servers): loopback only
        import psutil

        me = psutil.Process()
        listening = [
            (proc.pid, c.laddr.ip, c.laddr.port)
            for proc in [me, *me.children(recursive=True)]
            for c in proc.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert len(listening) >= 3 and all(ip == "127.0.0.1" for _, ip, _ in listening), listening
        # and it does work through the secured connection
        assert pool.executor.submit(_square, 7).result(timeout=60) == 49
        # the worker does not sample its stacks for a dashboard nobody shows (issue 18)
        assert pool.executor.submit(_profiling_on).result(timeout=60) is False
        # nor wakes every 20 ms to time its event loop (issue 18)
        assert pool.executor.submit(_tick_ms).result(timeout=60) == 1000.0
        # and samples its memory once a second, its system monitor every 2 s (issue 18)
        assert pool.executor.submit(_monitor_periods_s).result(timeout=60) == (1.0, 2.0)


@pytest.mark.skipif(not executors.tls_available(), reason="cryptography is not installed")
def test_local_cluster_is_loopback_only_and_uses_tls() -> None:
    _check_loopback_cluster("tls://")


@pytest.mark.skipif(not executors.tls_available(), reason="cryptography is not installed")
def test_clients_without_the_batchs_certificates_are_refused() -> None:
    from distributed import Client
    from distributed.comm.core import CommClosedError
    from distributed.security import Security

    with open_pool(ExecutorSpec(kind="dask", workers=1)) as pool:
        addr = pool.scheduler_address
        assert addr is not None and addr.startswith("tls://")
        # TLS with certificates of another CA (another local user's): the handshake fails
        with pytest.raises(CommClosedError, match="TLS certificate does not match"):
            Client(addr, security=Security.temporary(), timeout=5)
        # plain TCP to the same port: the server resets the connection
        with pytest.raises((CommClosedError, OSError)):
            Client(addr.replace("tls://", "tcp://"), timeout=5)
        # the batch's own client still works
        assert pool.executor.submit(_square, 3).result(timeout=60) == 9


def test_without_cryptography_the_cluster_is_loopback_tcp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(executors, "tls_available", lambda: False)
    assert executors.local_security() == (None, "tcp://")
    _check_loopback_cluster("tcp://")


@pytest.mark.parametrize(
    ("address", "loopback"),
    [
        ("tcp://127.0.0.1:8786", True),
        ("tls://127.0.0.5:8786", True),
        ("tcp://localhost:8786", True),
        ("tcp://[::1]:8786", True),
        ("tcp://10.0.0.5:8786", False),
        ("tcp://scheduler.lan:8786", False),
    ],
)
def test_loopback_addresses(address: str, loopback: bool) -> None:
    assert is_loopback_address(address) is loopback


def test_a_plain_tcp_lan_scheduler_is_warned_about(capsys: pytest.CaptureFixture[str]) -> None:
    from gearbench.cli.commands.batch import _warn_plain_tcp

    _warn_plain_tcp("tcp://10.0.0.5:8786")
    err = capsys.readouterr().err
    assert "plain TCP" in err and "tls://" in err and "docs/batch.md" in err
    for quiet in ("tcp://127.0.0.1:8786", "tls://10.0.0.5:8786", None):
        _warn_plain_tcp(quiet)
        assert capsys.readouterr().err == ""
