"""`cosim study` on a shared machine: its local cluster talks only to its own process (mutual
TLS with a key made per study), a remote cluster is reached with TLS files, a case that hangs
is recorded as failed after its timeout while the study goes on, and a design too large to
run is refused from its count before any case is built."""

from __future__ import annotations

import textwrap
import time

import pytest

pytest.importorskip("dask.distributed")

from cosim.cli.main import main  # noqa: E402
from cosim.study.engine import MAX_CASES, case_key, read_table, run_study  # noqa: E402


def _file(tmp_path, text, name="study.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_the_local_cluster_refuses_a_client_without_its_key():
    from dask.distributed import Client
    from distributed.security import Security

    from cosim.study.engine import _client

    client, cluster = _client(1, None)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        assert client.submit(pow, 2, 10, pure=False).result(timeout=30) == 1024  # its own client works
        # another user on the machine: plain TCP, TLS without a certificate, TLS with a certificate of
        # their own. Each is refused at the handshake, fast (not by a connect timeout)
        for attempt in (
            dict(address=address.replace("tls://", "tcp://")),
            dict(address=address),
            dict(address=address, security=Security.temporary()),
        ):
            with pytest.raises(Exception) as refused:  # noqa: PT011 — the kind depends on the attempt
                Client(**attempt, timeout="5s").close()
            assert "TimeoutError" not in type(refused.value).__name__, refused.value
        # the scheduler's HTTP server serves nothing (no routes) on its unauthenticated port
        import urllib.error
        import urllib.request

        info = client.scheduler_info()
        port = info.get("services", {}).get("dashboard")
        if port:
            with pytest.raises(urllib.error.HTTPError):
                urllib.request.urlopen(f"http://127.0.0.1:{port}/json/identity.json", timeout=5)
    finally:
        client.close()
        cluster.close()


class _HangOn:
    """A worker plugin making the case of one key hang (as an FMU stuck in its C code would)."""

    def __init__(self, key: str):
        self.key = key

    def setup(self, worker):
        import cosim.study.engine as engine

        real, key = engine._simulate, self.key

        def simulate(spec):
            if spec["key"] == key:
                time.sleep(120)  # far beyond the timeout: the case ends only by its worker's restart
            return real(spec)

        engine._simulate = simulate

    def teardown(self, worker):
        pass


@pytest.mark.filterwarnings("ignore:Port .* is already in use")
@pytest.mark.parametrize("hanging, client_lag", [(7e6, 0.0), (6e6, 0.5)], ids=["second-case", "first-case-slow-client"])
def test_a_hanging_case_is_a_timeout_row_and_the_study_goes_on(tmp_path, monkeypatch, hanging, client_lag):
    """The case that hangs is the second, or the first while the client lags after each submit
    (a loaded machine): that case has started before the client is done submitting, and its
    start must still be seen (else it never times out)."""
    import dask
    from dask.distributed import Client, LocalCluster, WorkerPlugin

    if client_lag:
        real_submit = Client.submit

        def lagging_submit(self, *args, **kwargs):
            future = real_submit(self, *args, **kwargs)
            time.sleep(client_lag)
            return future

        monkeypatch.setattr(Client, "submit", lagging_submit)

    study = _file(
        tmp_path,
        """
        duration = 0.2
        [factors]
        "pump.p" = [6e6, 7e6, 8e6]
        [[responses]]
        signal = "supply.p"
        kind = "max"
        """,
    )
    hang = case_key({"pump.p": hanging})
    plugin = type("HangOn", (_HangOn, WorkerPlugin), {})(hang)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with (
            LocalCluster(
                n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=50
            ) as cluster,
            Client(cluster) as client,
        ):
            client.register_plugin(plugin)
            t0 = time.monotonic()
            run = run_study(
                study,
                tmp_path / "out",
                scheduler=cluster.scheduler_address,
                progress=False,
                plots=False,
                case_timeout=2.0,
            )
            wall = time.monotonic() - t0
            # the hanging worker was restarted: the cluster has its worker again
            client.wait_for_workers(1, timeout=30)
    assert run.finished == 3 and run.counts == {"done": 2, "diverged": 0, "failed": 1}, run.counts
    rows = {r["pump.p"]: r for r in read_table(tmp_path / "out")}
    assert rows[hanging]["status"] == "failed" and rows[hanging]["message"] == "timeout after 2 s"
    assert all(rows[p]["status"] == "done" for p in (6e6, 7e6, 8e6) if p != hanging)
    assert rows[8e6]["max_supply.p"] > rows[6e6 if hanging != 6e6 else 7e6]["max_supply.p"]
    assert wall < 60, wall
    print("WALL", wall)


@pytest.mark.parametrize(
    "text, shown",
    [
        # 10^9 cases as a grid of three ranges, 10^18 as one of six, 10^9 Sobol samples
        (
            '[factors]\n"pump.p" = {start = 6e6, stop = 8e6, num = 1000}\n'
            "amplitude = {start = 1, stop = 9, num = 1000}\nfrequency = {start = 1, stop = 9, num = 1000}\n",
            "1e+09 cases",
        ),
        ("[factors]\n" + "".join(f'"p{i}" = {{start = 0, stop = 1, num = 1000}}\n' for i in range(6)), "1e+18 cases"),
        (
            '[design]\nsample = "sobol"\nn = 1000000000\n[factors]\n"pump.p" = {start = 6e6, stop = 8e6}\n',
            "design.n: must be <= 1e+06, got 1000000000",
        ),
    ],
)
def test_a_design_too_large_is_refused_from_its_count_at_once(tmp_path, capsys, text, shown):
    study = _file(
        tmp_path,
        'inputs = ["lift.u=sine:5:4"]\nduration = 0.2\n' + text + '[[responses]]\nsignal = "lift.u"\nkind = "max"\n',
    )
    code = main(["study", str(study), "-o", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and shown in err, err
    assert f"at most {MAX_CASES:,}" in err or f"<= {MAX_CASES:.0e}" in err  # the cap, in either wording
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "text, shown",
    [
        # every case would overflow its time grid, or build 10^300 steps, before these were refused
        ("duration = 1e300\n", "duration: must be <= 1e+06, got 1e+300"),
        ("duration = 1.0\nmacro_step = 1e-300\n", "macro_step: must be >= 1e-09, got 1e-300"),
        ("duration = 1.0\nmacro_step = 2.0\n", "macro_step = 2: expected 0 < step ≤ the duration (1 s)"),
        (
            "duration = 1.0\n[factors]\nmacro_step = [1e-3, 1e-300]\n",
            "factors.macro_step[1]: a duration of 1 s in steps of 1e-300 s is 1e+300 steps",
        ),
        (
            "duration = 1.0\n[factors]\nmacro_step = {start = 0, stop = 1e-3, num = 3}\n",
            "[factors] macro_step.start = 0: expected 0 < step",
        ),
    ],
)
def test_duration_and_macro_step_out_of_range_are_refused_at_load(tmp_path, capsys, text, shown):
    study = _file(tmp_path, text + '[[responses]]\nsignal = "supply.p"\nkind = "max"\n')
    code = main(["study", str(study), "-o", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and shown in err and str(study) in err, err
    assert not (tmp_path / "out").exists()


def test_the_case_cap_is_an_option(tmp_path, capsys):
    study = _file(
        tmp_path,
        'duration = 0.2\n[factors]\n"pump.p" = [6e6, 7e6, 8e6]\n"lift.m" = [1, 2]\n'
        '[[responses]]\nsignal = "supply.p"\nkind = "max"\n',
    )
    code = main(["study", str(study), "-o", str(tmp_path / "out"), "--no-progress", "--max-cases", "5"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "a grid of 3 pump.p × 2 lift.m is 6 cases; at most 5 are allowed (--max-cases)" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "options, shown",
    [
        (["--max-cases", "0"], "--max-cases 0: expected a whole number ≥ 1"),
        (["--tls-cert", "c.pem"], "are for --scheduler"),
        (["--scheduler", "tls://127.0.0.1:1", "--tls-cert", "c.pem"], "missing --tls-ca-file, --tls-key"),
        (
            ["--scheduler", "tcp://127.0.0.1:1", "--tls-ca-file", "a", "--tls-cert", "b", "--tls-key", "c"],
            "need a tls:// address",
        ),
        (
            ["--scheduler", "tls://127.0.0.1:1", "--tls-ca-file", "nofile.pem", "--tls-cert", "b", "--tls-key", "c"],
            "--tls-ca-file nofile.pem: no such file",
        ),
        (["--case-timeout", "0"], "expected a number of seconds > 0"),
        (["--case-timeout", "inf"], "expected a number of seconds > 0"),
    ],
)
def test_bad_cluster_options_are_one_message(tmp_path, capsys, monkeypatch, options, shown):
    monkeypatch.chdir(tmp_path)
    study = _file(
        tmp_path, 'duration = 0.2\n[factors]\n"pump.p" = [6e6]\n[[responses]]\nsignal = "lift.u"\nkind = "max"\n'
    )
    code = main(["study", str(study), "-o", str(tmp_path / "out"), "--no-progress", *options])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and shown in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.filterwarnings("ignore:Port .* is already in use")
def test_a_remote_cluster_with_tls_files_runs_the_study(tmp_path, capsys):
    """A cluster secured as docs/study.md sets one up: certificates in files, the scheduler at a
    tls:// address; the study reaches it with --tls-ca-file, --tls-cert and --tls-key, and
    without them is refused with one message."""
    from dask.distributed import LocalCluster
    from distributed.security import Security

    made = Security.temporary()  # one self-signed certificate: its own CA, for every role
    files = {}
    for name, text in (
        ("ca.pem", made.tls_ca_file),
        ("cert.pem", made.tls_client_cert),
        ("key.pem", made.tls_client_key),
    ):
        (tmp_path / name).write_text(text)
        files[name] = str(tmp_path / name)
    security = Security(
        require_encryption=True,
        tls_ca_file=files["ca.pem"],
        tls_scheduler_cert=files["cert.pem"],
        tls_scheduler_key=files["key.pem"],
        tls_worker_cert=files["cert.pem"],
        tls_worker_key=files["key.pem"],
        tls_client_cert=files["cert.pem"],
        tls_client_key=files["key.pem"],
    )
    study = _file(
        tmp_path, 'duration = 0.2\n[factors]\n"pump.p" = [6e6, 8e6]\n[[responses]]\nsignal = "supply.p"\nkind = "max"\n'
    )
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        protocol="tls://",
        security=security,
        silence_logs=50,
    ) as cluster:
        address = cluster.scheduler_address
        assert (
            main(
                [
                    "study",
                    str(study),
                    "-o",
                    str(tmp_path / "out"),
                    "--no-progress",
                    "--no-plots",
                    "--scheduler",
                    address,
                    "--tls-ca-file",
                    files["ca.pem"],
                    "--tls-cert",
                    files["cert.pem"],
                    "--tls-key",
                    files["key.pem"],
                ]
            )
            == 0
        )
        rows = read_table(tmp_path / "out")
        assert len(rows) == 2 and all(r["status"] == "done" for r in rows)
        # no certificate, or one of its own that the cluster's CA did not sign: one message, nothing left
        other = Security.temporary()
        for name, text in (("o.pem", other.tls_client_cert), ("o.key", other.tls_client_key)):
            (tmp_path / name).write_text(text)
        for extra in (
            [],
            [
                "--tls-ca-file",
                str(tmp_path / "o.pem"),
                "--tls-cert",
                str(tmp_path / "o.pem"),
                "--tls-key",
                str(tmp_path / "o.key"),
            ],
        ):
            capsys.readouterr()
            assert (
                main(
                    [
                        "study",
                        str(study),
                        "-o",
                        str(tmp_path / "out2"),
                        "--no-progress",
                        "--no-plots",
                        "--scheduler",
                        address,
                        *extra,
                    ]
                )
                == 2
            )
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "the TLS handshake failed" in err, err
            assert not (tmp_path / "out2").exists()


def test_a_local_cluster_that_will_not_stop_does_not_hold_the_study(tmp_path, monkeypatch):
    """Dask's LocalCluster.close has no limit of its own: the study bounds it, says so when it
    runs out, and returns with its table complete."""
    from distributed import LocalCluster

    import cosim.study.engine as engine

    study = _file(
        tmp_path,
        """
        duration = 0.05
        [factors]
        "pump.p" = [6e6, 7e6]
        [[responses]]
        signal = "supply.p"
        kind = "max"
        """,
    )
    real_close, limits = LocalCluster.close, []

    def stuck(self, timeout=None):
        limits.append(timeout)
        real_close(self)  # stopped after all, so that nothing is left behind by the test
        raise TimeoutError

    monkeypatch.setattr(LocalCluster, "close", stuck)
    said: list[str] = []
    run = run_study(study, tmp_path / "out", workers=1, progress=False, plots=False, log=said.append)
    assert run.counts == {"done": 2, "diverged": 0, "failed": 0}, run.counts
    assert len(read_table(tmp_path / "out")) == 2
    assert limits == [engine.CLOSE_TIMEOUT]
    assert any("did not stop within" in m for m in said), said
