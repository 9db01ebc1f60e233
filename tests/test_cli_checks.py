"""The command line's checks, run in this process (``cli.main``): bad input is
one line and exit code 2, named before anything runs or any session opens;
help everywhere. No process is started (the fast tier)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from auvhunt import cli
from tests.cli_inproc import _keep_warnings, cli_run  # noqa: F401 (an autouse fixture)
from tests.conftest import STATIC


def test_sweep_checks_every_point_before_running(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    # the second value of the axis is invalid: nothing runs, nothing is written
    r = cli_run("sweep", str(STATIC), "--vary", "channel.loss_probability=0.1,1.5",
                "--runs", "2", "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "channel.loss_probability" in r.stderr and "1.5" in r.stderr
    assert str(STATIC.name) in r.stderr
    assert not out.exists()


def cut_record(tmp_path: Path) -> Path:
    """A record cut before its first tick (a launch stopped during start-up):
    the header alone."""
    import msgpack

    from auvhunt.engine.record import pack_header, record_header
    from auvhunt.scenarios.schema import load

    path = tmp_path / "cut" / "record.msgpack"
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(pack_header(msgpack.Packer(), record_header(load(STATIC))))
    return path


def test_bad_arguments_exit_2_one_line(tmp_path: Path) -> None:
    cases = [
        ("montecarlo", str(STATIC), "--runs", "3", "--controllers", "hap-iapf,bogus"),
        ("montecarlo", str(STATIC), "--runs", "0"),
        ("run", str(tmp_path / "missing.toml")),
        ("run", str(STATIC), "--set", "fleet.coutn=3"),
        ("run", str(STATIC), "--set", "nonsense"),
        ("plot", str(tmp_path / "missing.msgpack")),
        ("launch", str(STATIC), "--set", "fleet.cout=3"),
        ("node", "agent", "--scenario", str(STATIC), "--run-id", "x", "--id", "99"),
        ("node", "world", "--scenario", str(tmp_path / "missing.toml"), "--run-id", "x"),
        ("sweep", str(STATIC), "--vary", "fleet.cuont=4,6"),
        ("sweep", str(STATIC), "--vary", "fleet.count"),
        ("sweep", str(STATIC)),
        ("plot", str(tmp_path)),
        ("sweep", str(STATIC), "--vary", "run.clock=lockstep,realtime"),
        ("sweep", str(STATIC), "--vary", "channel.loss_probability=0,0.1,0"),
        ("sweep", str(STATIC), "--vary", "fleet.controller=apf", "--controllers", "apf"),
        ("montecarlo", str(STATIC), "--set", "fleet.controller=apf", "--controllers", "apf"),
        ("montecarlo", str(STATIC), "--seeds", "5-2"),
        ("montecarlo", str(STATIC), "--seeds", "3,3"),
        ("montecarlo", str(STATIC), "--seeds", "0-2", "--set", "run.seed=4"),
        ("montecarlo", str(STATIC), "--set", "run.clock=realtime"),
        ("launch", str(STATIC), "--nodes", "agents:4-9", "--run-id", "x", "--connect",
         "tcp/127.0.0.1:7447"),
        ("launch", str(STATIC), "--nodes", "wrold", "--run-id", "x"),
        ("launch", str(STATIC), "--nodes", "agents:7-4", "--run-id", "x", "--connect",
         "tcp/127.0.0.1:7447"),
        ("launch", str(STATIC), "--nodes", ""),
        ("launch", str(STATIC), "--viewer", "host:port"),
        ("launch", str(STATIC), "--viewer", "70000"),
        ("plot", str(cut_record(tmp_path))),
        ("export", str(cut_record(tmp_path)), "--mcap", str(tmp_path / "cut.mcap")),
        ("run", str(STATIC), "--controller", "hap-iapff"),
        ("montecarlo", str(STATIC), "--runs", "2", "--jobs", "-1"),
        ("sweep", str(STATIC), "--vary", "fleet.estimator=last", "--jobs", "-1"),
        ("reproduce", "--runs", "2", "--jobs", "-1"),
        ("montecarlo", str(STATIC), "--runs", "2", "--controllers", "hap-iapf,"),
        ("montecarlo", str(STATIC), "--runs", "2", "--controllers", "apf,apf"),
    ]
    for args in cases:
        r = cli_run(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        if args[0] == "plot" and args[1] == str(tmp_path):
            assert "not a study folder" in r.stderr
        if args[:3] == ("launch", str(STATIC), "--nodes"):
            assert ("first agent id is above the last (give agents:4-7)" in r.stderr
                    or "--nodes: empty" in r.stderr or "--nodes: 'agents:4-9'" in r.stderr
                    or "'wrold' is not a node" in r.stderr), r.stderr
        if "cut" in " ".join(args):
            assert "the record holds no tick" in r.stderr
        if "--jobs" in args:
            assert "--jobs: must be at least 0" in r.stderr
        if "hap-iapf," in args:
            assert "an empty name" in r.stderr


def test_bad_node_options_are_named_before_any_session_opens(tmp_path: Path) -> None:
    node = ("node", "agent", "--id", "0", "--scenario", str(STATIC), "--run-id", "x")
    cases = [
        (("--connect", "notanendpoint"), "--connect 'notanendpoint': expected PROTOCOL/ADDRESS"),
        (("--connect", "tcp/127.0.0.1"), "--connect 'tcp/127.0.0.1': expected tcp/HOST:PORT"),
        (("--listen", "tcp/127.0.0.1:70000"), "--listen 'tcp/127.0.0.1:70000'"),
        # a documentation address (RFC 5737) that no machine here has
        (("--listen", "tcp/192.0.2.77:7447"), "--listen 'tcp/192.0.2.77:7447': this machine "
                                              "has no address 192.0.2.77"),
        (("--cfg", "nonsense"), "--cfg 'nonsense': expected KEY:VALUE"),
        (("--cfg", 'mode:"peer"x'), "--cfg 'mode:\"peer\"x': not JSON5"),
        (("--cfg", "no/such/key:1"), "--cfg 'no/such/key:1': unknown key"),
        (("--zenoh-config", str(tmp_path / "none.json5")), f"--zenoh-config {tmp_path}"),
    ]
    for extra, message in cases:
        r = cli_run(*node, *extra)
        assert r.returncode == 2, (extra, r.stderr)
        assert r.stderr.strip().splitlines() == [r.stderr.strip()], r.stderr
        assert message in r.stderr, (message, r.stderr)


@pytest.mark.parametrize(("args", "said"), [
    (("run", str(STATIC), "--seed", "-3"), "with --seed -3: run.seed: must be at least 0"),
    (("launch", str(STATIC), "--seed", "-3"), "with --seed -3: run.seed: must be at least 0"),
    (("run", str(STATIC), "--controller", "foo"),
     "with --controller foo: fleet.controller: 'foo' is not one of"),
    (("sweep", str(STATIC), "--vary", "channel.los_probability=0,0.3", "--runs", "1"),
     "with --vary channel.los_probability=0: channel.los_probability: unknown key"),
    (("sweep", str(STATIC), "--vary", "fleet.max_speed_mps=3,0.05", "--runs", "1"),
     "paper_static.toml with --vary fleet.max_speed_mps=0.05: fleet.min_speed_mps: V_min 0.1 "
     "exceeds fleet.max_speed_mps 0.05"),
    (("run", str(STATIC), "--set", "fleet.max_speed_mps=0.05"),
     "paper_static.toml with --set fleet.max_speed_mps=0.05: fleet.min_speed_mps: V_min 0.1"),
    (("launch", str(STATIC), "--nodes", "agents:4-7,agent:5", "--run-id", "x", "--connect",
      "tcp/127.0.0.1:7447"), "--nodes: 'agent:5': agent 5 is named twice"),
    (("launch", str(STATIC), "--nodes", "world,world", "--run-id", "x"),
     "--nodes: 'world': world is named twice"),
    (("montecarlo", str(STATIC), "--controllers", "", "--runs", "1"),
     "--controllers '': an empty name"),  # not the default three, silently
    (("run", str(STATIC), "--set", "obstacles[0].radius_m=5"),
     "obstacles[0].radius_m: an item of a list is not set by its index; give the whole list "
     "(--set 'obstacles=[{...}, ...]')"),
])
def test_a_bad_value_of_a_flag_is_named_by_the_flag(args: tuple[str, ...], said: str) -> None:
    r = cli_run(*args)
    assert r.returncode == 2 and said in r.stderr, r.stderr


def test_help_everywhere() -> None:
    for cmd in ("run", "launch", "node", "status", "stop", "compare", "montecarlo", "sweep",
                "reproduce", "validate",
                "plot", "keys"):
        r = cli_run(cmd, "--help")
        assert r.returncode == 0 and "usage" in r.stdout
    # the defaults are shown
    r = cli_run("montecarlo", "--help")
    flat = " ".join(r.stdout.split())
    assert "(default: 100; not with --seeds)" in flat and "(default: 0)" in flat
    assert "or the one of --set fleet.controller" in flat
    assert "(default 20)" in " ".join(cli_run("launch", "--help").stdout.split())
    from importlib.metadata import version

    r = cli_run("--version")
    assert r.returncode == 0 and r.stdout == f"auvhunt {version('auvhunt')}\n"


def test_launch_in_parts_names_what_is_missing() -> None:
    """A part of a fleet spread over machines is checked before any node
    starts: the option that is wrong or missing is named with its value."""
    base = ("launch", str(STATIC), "--out", "/nonexistent/never-written")
    cases = {
        ("--nodes", "agents:4-9", "--run-id", "x", "--connect", "tcp/127.0.0.1:7447"):
            "'agents:4-9': agent ids go from 0 to 7 (fleet.count = 8)",
        ("--nodes", "agents:4-7", "--connect", "tcp/127.0.0.1:7447"): "--run-id",
        ("--nodes", "agents:4-7", "--run-id", "x"): "--connect: --nodes 'agents:4-7' has no world",
        ("--nodes", "world,channel", "--run-id", "x"): "--listen: --nodes 'world,channel' runs",
        ("--nodes", "world", "--run-id", "x", "--listen", "tcp/0.0.0.0:0"): "fixed port",
    }
    for args, words in cases.items():
        r = cli_run(*base, *args)
        assert r.returncode == 2 and words in r.stderr, (args, r.stderr)


def test_plain_zenoh_beyond_loopback_warns_in_one_line(capsys: pytest.CaptureFixture) -> None:
    import auvhunt as ah
    from auvhunt.api.nodes import warn_if_open

    with pytest.warns(ah.OpenWarning, match="listening on tcp/0.0.0.0:7447 without --secure"):
        warn_if_open(["tcp/0.0.0.0:7447"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_open(["tcp/127.0.0.1:7447"])  # loopback only: nothing to say
        warn_if_open([], ["tcp/127.0.0.1:7447"], node=True)
    with pytest.warns(ah.OpenWarning, match="0.0.0.0"):  # a node's default, off loopback
        warn_if_open([], ["tcp/192.0.2.1:7447"], node=True)
    cli._note(ah.OpenWarning("listening on X"), ah.OpenWarning)
    assert capsys.readouterr().err == "auvhunt: warning: listening on X\n"


def test_launch_strict_exits_3_on_integrity_events(monkeypatch: pytest.MonkeyPatch,
                                                  tmp_path: Path) -> None:
    """--strict: the launch's own exit code says that the nodes refused what
    the fleet's own nodes never send (the security block of its metrics)."""
    import auvhunt as ah
    from auvhunt import api
    from auvhunt.studies.metrics import security_metrics, security_text

    sc = ah.load(STATIC, {"run.steps": 4})
    m = ah.run(sc).metrics
    clean = {"duplicate_commands": 0, "duplicates": {"world/0": 0}, "foreign_ctl": 0,
             "malformed_dropped": {"agent/1": 0}, "late_commands": 0, "stale_commands": 0,
             "impostor_commands": 0, "duplicate_identities": [], "auvs_lost": 0,
             "auvs_regained": 0, "refused_sessions": 0,
             "impostors_by_agent": {},
             "zenoh_refusal": ""}
    for forged, twice, refused, code in ((0, [], 0, 0), (3, [], 0, 3), (0, ["agent 3"], 0, 3),
                                         (0, [], 2, 3)):
        metrics = {**m, **clean, "foreign_ctl": forged, "duplicate_identities": twice,
                   "refused_sessions": refused}
        metrics["security"] = security_metrics(metrics)
        assert metrics["security"]["events"] == forged + len(twice) + refused
        assert ("Zenoh refused 2 TLS session(s)" in security_text(metrics["security"])) == (
            refused == 2)
        fleet = api.Fleet(sc, tmp_path, "r", {"world": 1}, None, metrics)
        monkeypatch.setattr(api, "launch", lambda *_a, _f=fleet, **_k: _f)
        r = cli_run("launch", str(STATIC), "--out", str(tmp_path), "--strict")
        assert r.returncode == code, r.stderr
        assert cli_run("launch", str(STATIC), "--out", str(tmp_path)).returncode == 0


def test_what_zenoh_refused_is_counted_from_the_node_logs(tmp_path: Path) -> None:
    """Refused TLS handshakes (Zenoh's TLS listener, warn: an alert, a
    certificate error, a plain peer's bytes) are counted from the node logs, the earliest named;
    connections closed before their handshake (a TCP probe), timeouts,
    Zenoh's other warnings, its access decisions (which it logs per subject,
    in clean runs too) and the nodes' own lines are not. A secure node's
    RUST_LOG keeps the user's and adds the TLS errors."""
    from auvhunt.fleet.zenoh_log import SECURE_DEFAULT, node_log_filter, refusals

    logs = tmp_path / "logs"
    logs.mkdir()
    tls, acl = "zenoh_link_tls::unicast:", "zenoh::net::routing::interceptor::access_control:"
    hint = ". Hint: increase the system open file limit."
    (logs / "world.log").write_text(
        "2026-12-23T22:28:50.001Z auvhunt node world 0: info: joined run r as Zenoh session 5\n"
        "2026-12-23T22:28:50.002Z auvhunt node world 0: warning: agent 3 is unauthorized to "
        "Put (ingress) on its key, they say\n"
        f"2026-12-23T22:28:57.598662Z  WARN acc-0 ThreadId(05) {tls} received fatal alert: "
        f"DecryptError{hint}\n"
        f"2026-12-23T22:28:58.000001Z  WARN acc-0 ThreadId(05) {tls} tls handshake eof{hint}\n"
        f"2026-12-23T22:28:58.100001Z  WARN acc-0 ThreadId(05) {tls} Timeout during TLS "
        f"handshake{hint}\n"
        "2026-12-23T22:28:58.200001Z  WARN net-0 ThreadId(03) zenoh_link_tls::utils: Skipping "
        "name verification of TLS server\n"
        f"2026-12-23T22:28:59.000001Z ERROR acc-0 ThreadId(05) {tls} peer sent no "
        f"certificates{hint}\n"
        f"2026-12-23T22:28:59.500001Z  WARN acc-0 ThreadId(05) {tls} received corrupt "
        f"message of type InvalidContentType{hint}\n")
    (logs / "channel.log").write_text(
        f"2026-12-23T22:29:01.000001Z TRACE rx-1 ThreadId(07) {acl} CertCommonName(agent-1) "
        "is authorized to Put (ingress) on auvhunt/r/tx/1\n"
        f"2026-12-23T22:29:02.000001Z TRACE rx-1 ThreadId(07) {acl} CertCommonName(agent-3) "
        "is unauthorized to Put (ingress) on auvhunt/r/truth\n")
    got = refusals(logs)
    assert got == {"refused_sessions": 3,
                   "first": "world: received fatal alert: DecryptError"}, got
    assert refusals(tmp_path / "none") == {"refused_sessions": 0, "first": ""}
    assert node_log_filter(None) == node_log_filter("") == SECURE_DEFAULT
    assert node_log_filter(f"error,{acl[:-1]}=trace") == (
        f"error,{acl[:-1]}=trace,zenoh_link_tls::unicast=warn")
    assert node_log_filter("debug,zenoh_link_tls=error") == "debug,zenoh_link_tls=error"


def test_revoke_and_record_bus_refuse_what_they_cannot_use(tmp_path: Path) -> None:
    """One line, exit 2, nothing changed: revoking the CA, a name with a path,
    with another fleet's ca.key, with a names.json that is not ours; a bus
    recording to a folder."""
    from auvhunt.fleet.secure import make_certs

    certs, other = tmp_path / "certs", tmp_path / "other"
    make_certs(certs, 4)
    make_certs(other, 4)
    before = {p.name: p.read_bytes() for p in certs.iterdir()}
    theirs = {p.name: p.read_bytes() for p in other.iterdir()}
    for args, says in ((["--revoke", "ca"], "the fleet CA cannot be revoked"),
                       (["--revoke", "../other/agent-1"], "holds no ../other/agent-1.pem"),
                       (["--revoke", ""], "--scenario is needed")):
        r = cli_run("certs", str(certs), *args)
        assert r.returncode == 2 and says in r.stderr and r.stderr.count("\n") == 1, r.stderr
    (certs / "ca.key").write_bytes((other / "ca.key").read_bytes())
    r = cli_run("certs", str(certs), "--revoke", "agent-3")
    assert r.returncode == 2 and "is not the key of" in r.stderr, r.stderr
    (certs / "ca.key").write_bytes(before["ca.key"])
    (certs / "names.json").write_text("{bad")
    r = cli_run("certs", str(certs), "--revoke", "agent-3")
    assert r.returncode == 2 and "names.json is not what auvhunt certs writes" in r.stderr
    (certs / "names.json").unlink()
    assert {p.name: p.read_bytes() for p in certs.iterdir()} == before  # nothing changed
    assert {p.name: p.read_bytes() for p in other.iterdir()} == theirs
    (tmp_path / "adir").mkdir()
    r = cli_run("launch", str(STATIC), "--record-bus", str(tmp_path / "adir"),
                "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "needs a file name" in r.stderr and "Traceback" not in r.stderr


def test_launch_keeps_another_runs_files_and_a_bus_recording_unless_forced(
        tmp_path: Path) -> None:
    """``launch --out`` of a folder that holds another run, and ``--record-bus``
    of a file already there: one line, exit 2, before any node starts, and
    the files are as they were."""
    import json

    held = tmp_path / "held"
    held.mkdir()
    metrics = {"scenario": "paper_static", "controller": "hap-iapf", "seed": 7}
    (held / "metrics.json").write_text(json.dumps(metrics))
    r = cli_run("launch", str(STATIC), "--out", str(held))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "holds another run (paper_static, hap-iapf, seed 7)" in r.stderr
    assert "--force" in r.stderr and json.loads((held / "metrics.json").read_text()) == metrics
    bus = tmp_path / "bus.mcap"
    bus.write_bytes(b"an earlier recording")
    r = cli_run("launch", str(STATIC), "--out", str(tmp_path / "run"), "--record-bus", str(bus))
    assert r.returncode == 2 and "the file is already there" in r.stderr, r.stderr
    assert bus.read_bytes() == b"an earlier recording" and not (tmp_path / "run").exists()


def test_a_bus_recording_in_place_of_a_file_the_launch_writes_is_refused(
        tmp_path: Path) -> None:
    """``--record-bus`` of a run file in --out (the record would overwrite
    it, silently) or of one under its logs (which the launch clears): one
    line, exit 2, before any node starts; a name of the user's own is kept."""
    out = tmp_path / "run"
    for name in ("record.msgpack", "metrics.json", "logs/bus.mcap", ".run-before/bus.mcap"):
        r = cli_run("launch", str(STATIC), "--out", str(out), "--record-bus", str(out / name))
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert "is the launch's own" in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not (out / "nodes.json").exists()


def test_agents_per_process_refuses_what_it_cannot_keep_apart(tmp_path: Path) -> None:
    """``--agents-per-process`` above 1: one line, exit 2, before any node
    starts, for a count below 1, secure mode, and a scripted fault that names
    an agent: its kill, or its messages in a partition (the fault would hit
    every agent of its process). A fault on the channel alone is fine."""
    import auvhunt as ah
    from auvhunt.api.base import ArgumentError

    base = STATIC.read_text()
    faults = {"partition": '[[faults]]\nkind = "partition"\nnodes = ["agent 5"]\n'
                           'at_tick = 5\nduration_s = 1.0\n',
              "kill": '[[faults]]\nkind = "kill"\nnode = "agent 2"\nat_tick = 5\n'}
    for name, text in faults.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(base + "\n" + text)
        r = cli_run("launch", str(path), "--agents-per-process", "4",
                    "--out", str(tmp_path / name))
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert "faults[0]" in r.stderr and "would hit every agent of its process" in r.stderr
        assert not (tmp_path / name / "nodes.json").exists()
    r = cli_run("launch", str(STATIC), "--agents-per-process", "2", "--secure",
                str(tmp_path / "certs"), "--out", str(tmp_path / "s"))
    assert r.returncode == 2 and "in secure mode each agent runs in a process" in r.stderr
    for bad in (0, 2.5, "4", None, True):
        with pytest.raises(ArgumentError, match=r"give a whole number, 1 or more"):
            ah.launch(ah.load(STATIC), out=tmp_path / "z", agents_per_process=bad)


def test_a_start_timeout_not_above_zero_and_an_agent_without_id_are_bad_input(
        tmp_path: Path) -> None:
    """One line, exit 2, nothing started or written; a default the help
    already names is not named twice."""
    for value in ("-1", "0", "nan"):
        r = cli_run("launch", str(STATIC), "--start-timeout", value, "--out",
                    str(tmp_path / "run"))
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert "--start-timeout" in r.stderr and "above 0" in r.stderr
    assert not (tmp_path / "run").exists()
    r = cli_run("node", "agent", "--scenario", str(STATIC), "--run-id", "r")
    assert r.returncode == 2 and "an agent needs an id in 0..7, and none was given" in r.stderr
    r = cli_run("launch", "--help")
    assert "(default 20)" in " ".join(r.stdout.split())
    assert "(default: 20.0)" not in " ".join(r.stdout.split())


def test_a_value_set_for_a_controller_the_run_does_not_use_is_noted(tmp_path: Path) -> None:
    """A ``--set`` into another controller's table changes nothing: the run
    says so, and its metrics name the value as set (not as used)."""
    gain = "controller.apf.attraction_gain=2"
    r = cli_run("run", str(STATIC), "--set", gain, "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    assert (f"auvhunt: note: --set {gain}: this run's controller is hap-iapf, not apf, so the "
            "value is not used") in r.stderr
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["overrides"] == {"controller.apf.attraction_gain": "2"}
    used = cli_run("run", str(STATIC), "--controller", "apf", "--set", gain,
                   "--out", str(tmp_path / "b"))
    assert used.returncode == 0 and "note" not in used.stderr, used.stderr


def test_an_out_that_is_a_file_is_bad_input_before_anything_runs(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--out`` of a file, or of a path under one, and ``--record-bus``
    under a file: one line naming the file, exit 2, no episode run, the
    file as it was."""
    import auvhunt.engine
    import auvhunt.studies.metrics
    import auvhunt.studies.reproduce

    def no_run(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("an episode ran")

    for module in (auvhunt.engine, auvhunt.studies.metrics, auvhunt.studies.reproduce):
        monkeypatch.setattr(module, "run_episode", no_run)
    afile = tmp_path / "afile"
    afile.write_text("mine")
    commands = [("run", str(STATIC)), ("launch", str(STATIC)),
                ("montecarlo", str(STATIC), "--runs", "2", "--jobs", "1"),
                ("sweep", str(STATIC), "--runs", "2", "--jobs", "1", "--vary",
                 "fleet.estimator=last,kalman"),
                ("reproduce", "--runs", "2", "--jobs", "1")]
    for args in commands:
        for out, says in ((afile, f"{afile}: is a file, not a folder; give a folder for --out"),
                          (afile / "sub", f"{afile / 'sub'}: {afile} is a file, not a folder")):
            r = cli_run(*args, "--out", str(out))
            assert r.returncode == 2, (args, r.stderr)
            assert r.stderr.startswith("auvhunt: error: ") and r.stderr.count("\n") == 1
            assert says in r.stderr, (args, r.stderr)
    r = cli_run("launch", str(STATIC), "--out", str(tmp_path / "run"), "--record-bus",
                str(afile / "bus.mcap"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"--record-bus {afile / 'bus.mcap'}: {afile} is a file, not a folder" in r.stderr
    assert afile.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
