"""An outsider on a live ``gcs run``: refused at the router without the run's credentials;
with them (an insider of the router, but without the run key) its forged Hellos, forged
Phase and replayed frames are dropped and counted, and the run's results are those of a run
without it (lockstep runs are deterministic)."""

from __future__ import annotations

import json
import stat
import threading
from pathlib import Path
from typing import Any

import pytest
import zenoh

from gcs.sitl.run import LiveStatus, SitlOptions, SitlRun
from uav_agent.adapters.mesh_envelope import Envelope
from uav_agent.adapters.zenoh_mesh import close_session, zenoh_config
from uav_agent.config import load_scenario
from uav_agent.mesh.hello import Hello
from uav_agent.security import Mac, RunKey
from uav_agent.sitl.protocol import Phase, PhaseKind, seal

pytestmark = pytest.mark.timeout(400)

SCENARIO = "scenarios/sitl-small.yaml"
DURATION_S = 30.0
KEY = RunKey(bytes(range(32)))
FORGER = Mac(RunKey(bytes(32)).mac_key)
"""A key that is not the run's: what an outsider without the run key can tag with."""


def _scenario() -> Any:
    return load_scenario(
        SCENARIO, [f"run.duration_s={DURATION_S}", f"run.metrics_end_s={DURATION_S}"]
    )


def _free_endpoint() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _outputs(out: Path) -> tuple[Any, str]:
    metrics = json.loads((out / "metrics.json").read_text())
    return metrics["summary"], (out / "events.jsonl").read_text()


def _forged_hello(t: float) -> bytes:
    hello = Hello(
        node_id=77,
        send_time_s=t,
        position=(3000.0, 600.0),
        velocity=(0.0, 0.0),
        patch_centre_cell=(30, 6),
        patch=(0,) * 25,
        hop_count=0,
        energy_pct=100.0,
        il=0,
        bs_seq=2**32 - 1,
    )
    return hello.encode()


class Outsider:
    """Joins the router with its credentials, records what passes, and forges."""

    def __init__(self, endpoint: str) -> None:
        self.session = zenoh.open(zenoh_config("client", listen=[], connect=[endpoint], key=KEY))
        self.recorded: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()

        def record(sample: zenoh.Sample) -> None:
            with self._lock:
                if len(self.recorded) < 2000:
                    self.recorded.append((str(sample.key_expr), sample.payload.to_bytes()))

        self._subs = [
            self.session.declare_subscriber(k, record)
            for k in ("swarm/mesh/**", "swarm/sync/phase", "swarm/sync/ack/*")
        ]
        self.forged = 0

    def forge(self, t: float) -> None:
        hello = _forged_hello(t)
        for sender, seq in ((77, 0), (3, 2**32 - 1)):
            envelope = Envelope.make(sender, None, (3000.0, 600.0), t, seq, hello)
            for ix in range(0, 7):
                for iy in range(0, 4):
                    self.session.put(f"swarm/mesh/cell/{ix}/{iy}", envelope.encode(FORGER))
                    self.forged += 1
        phase = Phase(2**32 - 1, t + 1.0, PhaseKind.STEP)
        self.session.put("swarm/sync/phase", seal(phase.encode(), 0, 2**64 - 1, FORGER))
        self.session.put("swarm/sync/phase/2", seal(phase.encode(), 0, 0, FORGER))
        self.forged += 2

    def replay(self) -> None:
        """Play back what the run sent, genuinely tagged, once more."""
        with self._lock:
            recorded = list(self.recorded)
        for key, data in recorded:
            self.session.put(key, data)
        self.forged += len(recorded)

    def close(self) -> None:
        close_session(self.session)


def test_an_outsider_is_refused_or_dropped_and_changes_nothing(tmp_path: Path) -> None:
    clean_out = tmp_path / "clean"
    clean = SitlRun(_scenario(), SitlOptions(out_dir=clean_out, seed=1))
    clean.run()
    assert clean.auth_rejected == 0
    assert (
        json.loads((clean_out / "metrics.json").read_text())["extra"]["sitl"]["auth_rejected"] == 0
    )

    out = tmp_path / "attacked"
    endpoint = _free_endpoint()
    refused: list[str] = []
    checked: list[str] = []
    key_files: list[Path] = []
    outsider: list[Outsider] = []

    def progress(st: LiveStatus) -> None:
        if not refused:
            # No credentials: the router refuses the session.
            try:
                s = zenoh.open(zenoh_config("client", listen=[], connect=[endpoint]))
            except zenoh.ZError as err:
                refused.append(str(err))
            else:
                close_session(s)
                refused.append("ADMITTED")
            # Wrong credentials (another run's key): refused too.
            try:
                s = zenoh.open(
                    zenoh_config("client", listen=[], connect=[endpoint], key=RunKey(bytes(32)))
                )
            except zenoh.ZError as err:
                refused.append(str(err))
            else:
                close_session(s)
                refused.append("ADMITTED")
        if not checked and st.pids:
            for name, pid in sorted(st.pids.items()):
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                assert KEY.hex().encode() not in b" ".join(argv), name
                if name.startswith("uav"):
                    path = Path(argv[argv.index(b"--key-file") + 1].decode())
                    assert stat.S_IMODE(path.stat().st_mode) == 0o600
                    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
                    key_files.append(path)
                    environ = Path(f"/proc/{pid}/environ").read_bytes()
                    assert KEY.hex().encode() not in environ
                checked.append(name)
        if st.t >= 4.0 and not outsider:
            outsider.append(Outsider(endpoint))
        if outsider and 5.0 <= st.t <= 15.0:
            outsider[0].forge(st.t)
        if outsider and min(abs(st.t - 10.0), abs(st.t - 16.0)) < 1e-6:
            outsider[0].replay()

    run = SitlRun(
        _scenario(),
        # Agents in their own interpreters, so that their command lines are those checked
        # for the key (forked ones carry the zygote's); the clean run's were forked: the
        # same outputs also say forking changes nothing.
        SitlOptions(out_dir=out, seed=1, zenoh_endpoint=endpoint, run_key=KEY, fork_agents=False),
        progress,
    )
    try:
        run.run()
    finally:
        for o in outsider:
            o.close()
    assert refused and "ADMITTED" not in refused
    assert any(name.startswith("uav") for name in checked)
    assert outsider and outsider[0].forged > 0 and outsider[0].recorded
    # Nothing the outsider sent changed the run: the same metrics and events.
    assert _outputs(out) == _outputs(clean_out)
    counters = run.counters
    assert run.auth_rejected > 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["extra"]["sitl"]["auth_rejected"] == run.auth_rejected
    # ... but the run says an outsider was seen: degraded, with the reason, where the clean
    # run is ok.
    assert metrics["status"] == "degraded"
    assert "auth_rejected" in {r["code"] for r in metrics["reasons"]}
    assert json.loads((clean_out / "metrics.json").read_text())["status"] == "ok"
    # Each kind of forgery met its check: agents and the BS, mesh and run control.
    assert counters.get("mesh_auth_unknown_sender", 0) > 0  # node 77
    assert counters.get("mesh_auth_bad_mac", 0) > 0  # "node 3" under the wrong key
    assert counters.get("bs_mesh_auth_unknown_sender", 0) > 0
    assert counters.get("sync_auth_bad_mac", 0) > 0  # the forged Phases, at the agents
    replays = sum(v for k, v in counters.items() if k.endswith(("auth_replay", "auth_late")))
    assert replays > 0
    assert counters.get("phases_stale", 0) == counters.get("process_phases_stale", 0) == 0
    # The key's private directory is gone with the run.
    assert key_files and not any(path.parent.exists() for path in key_files)
    print({k: v for k, v in sorted(counters.items()) if "auth_" in k})


def test_gcs_run_key_file_becomes_the_run_s_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import gcs.sitl.run
    from gcs import cli
    from uav_agent.security import write_key_file

    path = tmp_path / "shared.key"
    write_key_file(path, KEY)
    taken: list[RunKey | None] = []

    class Recorder:
        def __init__(self, _scenario: Any, options: SitlOptions, _progress: Any) -> None:
            taken.append(options.run_key)

        def run(self) -> None:
            raise gcs.sitl.run.SitlError("recorded; nothing started")

    monkeypatch.setattr(gcs.sitl.run, "SitlRun", Recorder)
    argv = ["run", SCENARIO, "--key-file", str(path), "--out", str(tmp_path / "r"), "--quiet"]
    assert cli.main(argv) == 1
    assert taken == [KEY]
