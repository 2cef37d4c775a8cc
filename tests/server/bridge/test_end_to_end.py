"""The rig over UDP, end to end, against a `tribo plant` process started by the test:

- `tribo run --io udp://...` gives the trace and the per-step figures of the same recipe
  in process with the same seed, with no missed reply: the thermocouples' temperatures
  too, at the room's temperature at the start and rising with the friction's heat;
- a plant simulating a LuGre pair gives the presliding step's figures and trace bit for bit;
- killing the plant mid-run fails the run with the link's reason within the configured
  number of periods (counted in samples, not in wall time); the next run is refused while
  the plant is down and runs again once it is back;
- the console (`create_app(..., io=...)`) runs a run over UDP and shows the link.

The recipe is a shortened stribeck-200N (the same steps, with a harmonic force and an
oscillation added: ~10.5 s at real time rather than 70 s); the full example is
benchmarks/bench_udp.py's.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

from tests.localclient import local_client
from tests.server.bridge.conftest import PlantProcess
from tests.waiting import wait_for, wait_until
from tribo.controller.lifecycle import RunStatus
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.cli import main
from tribo.server.control.commands import Abort, ResetLatch, StartRun
from tribo.server.control.messages import (
    RefusalCause,
    Refused,
    Reply,
    RunEnded,
    RunStarted,
    StateChanged,
)
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import SampleRing
from tribo.server.headless.run import write_run
from tribo.server.storage import Store

STRIBECK_SHORT = {
    "name": "stribeck-short",
    "controller": {"tuning": "damping_optimum", "feedforward": False,
                   "friction_compensation": True},
    "steps": [
        {"type": "touchdown", "force_n": 200, "lowering_speed_rpm": 330, "speed_reversal": True},
        {"type": "record_profile", "rpm": 20, "revolutions": 1},
        {"type": "force", "force_n": 250, "duration_s": 0.5},
        {"type": "disk_speed", "rpm": 33, "duration_s": 1.0},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
         "periods": 1, "stribeck": True},
        # the dynamic-friction steps: the normal force swept, the disk reversing
        {"type": "harmonic_force", "force_n": 250, "amplitude_n": 50, "frequency_hz": 2.0,
         "periods": 2},
        {"type": "oscillation", "amplitude_mm": 5, "frequency_hz": 1.0, "cycles": 2},
        {"type": "hold", "duration_s": 0.5},
        {"type": "lift_off"},
    ],
}
PRESLIDING = {"name": "presliding", "steps": [
    {"type": "touchdown", "force_n": 200},
    {"type": "presliding", "amplitude_um": 1, "frequency_hz": 2, "cycles": 3,
     "breakaway_mu_per_s": 1},
    {"type": "lift_off"}]}
LUGRE = {"friction_pair": {"dynamics": {"model": "lugre"}}}
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 100},
                                  {"type": "disk_speed", "rpm": 33, "duration_s": 3600}]}
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 0.5},
                                    {"type": "lift_off"}]}
WAIT_S = 60.0  # what a test waits for an event at most (never reached when all is well)
TEMPERATURES = ("specimen_temp_c", "disk_temp_c", "load_cell_temp_c")


def _columns(trace: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Columns of a trace.csv as numbers (an empty cell: nan)."""
    with trace.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return {n: np.array([float(r[n]) if r[n] else math.nan for r in rows]) for n in names}


def udp_and_in_process(plant: PlantProcess, recipe: dict, tmp_path: Path, capsys,
                       rig_file: Path | None = None) -> tuple[dict, dict]:
    """`tribo run` of `recipe` over the plant, unpaced, with no reply missed (into
    tmp_path/udp), and the same run in process with the same seed (tmp_path/sim): their
    summaries."""
    recipe_file = tmp_path / "recipe.json"
    recipe_file.write_text(json.dumps(recipe))
    rig_args = [] if rig_file is None else ["--rig", str(rig_file)]
    code = main(["run", str(recipe_file), "--seed", "3", *rig_args,
                 "--out", str(tmp_path / "udp"), "--io",
                 f"{plant.url}?reply_timeout_ms=1000", "--pace", "fast"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "0 missed, 0 late" in out
    rig = load_rig(None if rig_file is None else json.loads(rig_file.read_text()))
    reference = write_run(validate_recipe(recipe, rig), rig, 3, tmp_path / "sim")
    return json.loads((tmp_path / "udp" / "summary.json").read_text()), reference


def test_tribo_run_over_udp_gives_the_in_process_numbers(plant, tmp_path, capsys):
    """Tolerance: none. The plant is the in-process simulation itself, restarted with the
    run's seed by the hello, and what crosses the wire is lossless (encoder counts as
    int64, the load cell's newtons as float64), converted to angles and speeds by the one
    function every backend uses; so with no reply missed the trace is the same bit for
    bit, and so are the figures. A missed reply would repeat a period's readings and
    change what follows, so the run is unpaced (`--pace fast`, which a simulated bridge
    accepts) with a reply deadline of 1 s: a reply is waited for, however busy the host,
    and the test asserts none was missed. (The paced loop over UDP is the console's, below.)"""
    over_udp, reference = udp_and_in_process(plant, STRIBECK_SHORT, tmp_path, capsys)
    rig = load_rig(None)
    assert over_udp["io"]["missed_replies"] == 0 and over_udp["io"]["late_replies"] == 0
    assert over_udp["io"]["replies"] == over_udp["samples"] - 1  # the last is never read
    assert [s["type"] for s in over_udp["steps"]] == [s["type"] for s in reference["steps"]]
    assert [s["figures"] for s in over_udp["steps"]] == json.loads(json.dumps(
        [s["figures"] for s in reference["steps"]]))
    assert over_udp["stribeck_fit"] == pytest.approx(reference["stribeck_fit"], rel=0, abs=0)
    for name in ("trace.csv", "profile.csv", "stribeck.csv"):
        assert (tmp_path / "udp" / name).read_bytes() == (tmp_path / "sim" / name).read_bytes()
    # the thermocouples crossed the bridge: what the simulated rig read, in every period
    names = (*TEMPERATURES, "tangential_force_n", "sliding_speed_m_s")
    udp = _columns(tmp_path / "udp" / "trace.csv", names)
    sim = _columns(tmp_path / "sim" / "trace.csv", names)
    th = rig.thermal
    for name in TEMPERATURES:
        assert np.isfinite(udp[name]).all(), name
        assert np.array_equal(udp[name], sim[name]), name
        # the first half second: the room's temperature, within 10 sigma of the noise
        assert np.abs(udp[name][:250] - th.ambient_temp_c).max() < 10 * th.thermocouple_noise_c
    # the specimen warms by the friction's heat: at most its share of the work over its heat
    # capacity (it also cools, and its thermocouple lags a second), but most of it, for the
    # 10.6 s run is short of its 120 s time constant
    work_j = float(np.sum(np.abs(udp["tangential_force_n"] * udp["sliding_speed_m_s"]))
                   * rig.sampling.period_s)
    adiabatic_k = th.partition_specimen * work_j / th.specimen_heat_capacity_j_per_k
    rise = {n: float(udp[n][-125:].mean() - udp[n][:250].mean()) for n in TEMPERATURES}
    assert adiabatic_k > 0.5  # heat enough to tell from the 0.05 degC noise
    assert 0.5 * adiabatic_k < rise["specimen_temp_c"] < 1.05 * adiabatic_k, (rise, adiabatic_k)
    assert rise["disk_temp_c"] < 0.5 * rise["specimen_temp_c"]  # 15 times the heat capacity


def test_the_presliding_over_udp_gives_the_in_process_numbers(tmp_path, capsys):
    """A `tribo plant` simulating a LuGre pair: the presliding step's torque cascade,
    stiffness and breakaway over the wire are the in-process run's, bit for bit (as above:
    unpaced, no reply missed), and the stiffness is the pair's sigma0 F_n within 10 %."""
    rig_file = tmp_path / "lugre.json"
    rig_file.write_text(json.dumps(LUGRE))
    plant = PlantProcess("--seed", "7", "--rig", str(rig_file))
    try:
        over_udp, reference = udp_and_in_process(plant, PRESLIDING, tmp_path, capsys,
                                                 rig_file)
    finally:
        plant.stop()
    assert [s["figures"] for s in over_udp["steps"]] == json.loads(json.dumps(
        [s["figures"] for s in reference["steps"]]))
    fig = over_udp["steps"][1]["figures"]
    assert fig["presliding_error"] is None and fig["broke_away"] is True
    assert fig["stiffness_n_per_m"] == pytest.approx(5e4 * fig["normal_force_n"], rel=0.10)
    assert (tmp_path / "udp" / "trace.csv").read_bytes() == (
        tmp_path / "sim" / "trace.csv").read_bytes()


def test_tribo_identify_over_udp_finds_the_in_process_model(plant, tmp_path, capsys):
    """Commissioning a rig behind a bridge: the same model.json as in process with the same
    seed (unpaced with a reply deadline of 1 s, as above: no reply missed)."""
    io = f"{plant.url}?reply_timeout_ms=1000"
    code = main(["identify", "--seed", "5", "--out", str(tmp_path / "udp"), "--io", io,
                 "--pace", "fast"])
    assert code == 0, capsys.readouterr()
    assert main(["identify", "--seed", "5", "--out", str(tmp_path / "sim")]) == 0
    over_udp = json.loads((tmp_path / "udp" / "model.json").read_text())
    assert over_udp == json.loads((tmp_path / "sim" / "model.json").read_text())
    assert over_udp["source"] == "identified"
    assert json.loads((tmp_path / "udp" / "summary.json").read_text())["io"][
        "missed_replies"] == 0


@pytest.mark.parametrize("argv, message", [
    (["--io", "udp://127.0.0.1"], "argument --io: a bridge is udp://HOST:PORT"),
    (["--io", "udp://127.0.0.1:9000?max_missed=0"], "max_missed is an integer from 1"),
    (["--io", "serial:///dev/ttyS0"], "argument --io: --io is 'sim' or udp://HOST:PORT"),
])
def test_a_bad_io_is_refused_in_one_line(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "examples/stribeck-200N.json", "--out", str(tmp_path), *argv])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and "Traceback" not in "".join(err)


def test_an_unreachable_bridge_is_refused_in_one_line(tmp_path, capsys):
    import socket

    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))  # bound, never answers
    port = silent.getsockname()[1]
    try:
        code = main(["run", str(Path(__file__).parents[3] / "examples" / "stribeck-200N.json"),
                     "--out", str(tmp_path / "out"), "--io", f"udp://127.0.0.1:{port}"])
    finally:
        silent.close()
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"tribo: --io udp://127.0.0.1:{port}: bridge 127.0.0.1:{port}: no answer "
                   "to the handshake within 2 s (is `tribo plant` or the rig's bridge running "
                   "there?)"]
    assert not (tmp_path / "out").exists()


def test_serve_refuses_an_unreachable_bridge_in_one_line(tmp_path, capsys):
    import socket

    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    try:
        code = main(["serve", "--data-dir", str(tmp_path / "data"), "--io",
                     f"udp://127.0.0.1:{port}?max_missed=5"])
    finally:
        silent.close()
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no answer to the handshake" in err[0]
    assert not (tmp_path / "data").exists()  # refused before anything was made


class _Messages:
    """A control process's messages, read as they come, waited for by predicate."""

    def __init__(self, handle: ControlProcess, ring: SampleRing) -> None:
        self.handle, self.ring, self.seq = handle, ring, ring.count
        self.all: list = []
        self.cursor = 0

    def wait(self, predicate, timeout_s: float = WAIT_S):
        def found() -> tuple | None:
            _, self.seq, _ = self.ring.read_since(self.seq)  # keep the ring drained
            self.all.extend(self.handle.poll_messages())
            for i in range(self.cursor, len(self.all)):
                if predicate(self.all[i]):
                    self.cursor = i + 1
                    return (self.all[i],)
            self.handle.wait_readable(0.05)  # until a message may be there
            return None

        return wait_until(found, timeout_s, lambda: f"the message; the last: {self.all[-5:]}",
                          interval_s=0)[0]


def test_a_killed_plant_fails_the_run_within_max_missed_periods_and_comes_back(tmp_path):
    max_missed = 10
    plant = PlantProcess("--seed", "1")
    url = f"{plant.url}?max_missed={max_missed}"
    reason = (f"interlock rig_io: bridge {plant.host}:{plant.port}: no reply for {max_missed} "
              "periods")
    with SampleRing() as ring:
        handle = ControlProcess(ring.name, {}, "realtime", io=url)
        handle.start()
        try:
            assert handle.wait_ready(60)
            m = _Messages(handle, ring)
            handle.send(StartRun(1, LONG, {}, 4))
            m.wait(lambda x: isinstance(x, RunStarted) and x.run_id == 1)
            m.wait(lambda x: isinstance(x, StateChanged) and x.run_id == 1 and x.step == 1)
            stopped = plant.stop()  # SIGTERM: it says how many periods it stepped
            periods = int(re.search(r"\((\d+) since the last reset\)", stopped).group(1))
            ended = m.wait(lambda x: isinstance(x, RunEnded) and x.run_id == 1)
            assert ended.status is RunStatus.FAILED and ended.reason == reason
            samples = ended.summary["samples"]
            # the run stopped within max_missed periods of the plant's last one: the
            # period that sees the tenth miss in a row is the run's last
            assert periods < samples <= periods + max_missed + 1
            assert ended.summary["duration_s"] == pytest.approx(samples * 0.002)
            assert ended.summary["io"]["max_consecutive_missed"] >= max_missed
            assert "rig_fault" in [e["kind"] for e in ended.summary["events"]]
            assert ended.truth == {}
            # the trip latched: the next run is refused until a reset, which is refused
            # while the plant is down, naming the bridge
            handle.send(StartRun(2, SHORT, {}, 4))
            refused = m.wait(lambda x: isinstance(x, Refused) and x.run_id == 2)
            assert refused.cause is RefusalCause.LATCHED
            assert "interlock trip (rig_io) is latched" in refused.message
            handle.send(ResetLatch(7))
            refused = m.wait(lambda x: isinstance(x, Refused) and x.request_id == 7)
            assert refused.cause is RefusalCause.UNSAFE
            assert f"bridge {plant.host}:{plant.port}" in refused.message
            # the plant is back on the same port: the reset succeeds, runs run again
            plant = PlantProcess("--listen", f"{plant.host}:{plant.port}")
            handle.send(ResetLatch(8))
            m.wait(lambda x: isinstance(x, Reply) and x.request_id == 8)
            handle.send(StartRun(3, LONG, {}, 4))
            m.wait(lambda x: isinstance(x, RunStarted) and x.run_id == 3)
            m.wait(lambda x: isinstance(x, StateChanged) and x.run_id == 3 and x.step == 1)
            handle.send(Abort(3))
            ended = m.wait(lambda x: isinstance(x, RunEnded) and x.run_id == 3)
            assert ended.status is RunStatus.ABORTED
            # a miss at real time is a reply that came late, counted when the next period
            # reads it; the run's last period's, if it missed, is read by no period of it
            io = ended.summary["io"]
            assert io["late_replies"] <= io["missed_replies"] <= io["late_replies"] + 1
        finally:
            handle.stop()
            plant.stop()


LINK_BACK_S = 5.0
"""How soon the idle loop's latch must read resettable once the plant is back: it tries a
new session every LINK_RETRY_S (1 s, `server.control.rig_session`); a plant that has
started answers within a period."""


def test_a_latch_becomes_resettable_once_a_restarted_plant_is_back():
    """The plant stops while the rig is idle: the lost link trips rig_io and latches, not
    resettable while the plant is down, saying why. A restarted plant refuses every cycle
    of the old session: the idle loop opens a new one by itself, so `safe` (the console's
    `resettable`) follows the rig within seconds, without a reset being asked first; a
    link lost again later trips again."""
    max_missed = 10
    plant = PlantProcess("--seed", "1")
    url = f"{plant.url}?max_missed={max_missed}"
    latch = "interlock trip (rig_io)"
    with SampleRing() as ring:
        handle = ControlProcess(ring.name, {}, "realtime", io=url)
        handle.start()
        try:
            assert handle.wait_ready(60)
            m = _Messages(handle, ring)
            m.wait(lambda x: isinstance(x, StateChanged) and x.safe and x.latch is None)
            plant.stop()
            down = m.wait(lambda x: isinstance(x, StateChanged) and x.latch == latch)
            assert not down.safe
            assert f"no reply for {max_missed} periods" in down.unsafe, down
            plant = PlantProcess("--listen", f"{plant.host}:{plant.port}")
            back = time.monotonic()
            up = m.wait(lambda x: isinstance(x, StateChanged) and x.safe)
            assert time.monotonic() - back < LINK_BACK_S
            assert up.latch == latch and up.unsafe is None  # still latched: a reset releases
            handle.send(ResetLatch(8))
            m.wait(lambda x: isinstance(x, Reply) and x.request_id == 8)
            plant.stop()  # the new session's engine trips on a lost link too
            again = m.wait(lambda x: isinstance(x, StateChanged) and x.latch == latch)
            assert not again.safe
        finally:
            handle.stop()
            plant.stop()


def test_the_console_runs_over_udp(plant, tmp_path):
    app = create_app(Store(f"sqlite:///{tmp_path / 'tribo.db'}"), load_rig(None), "realtime",
                     io=plant.url)
    with local_client(app) as client:
        run = client.post("/api/runs", json={"recipe": SHORT, "seed": 5}).json()
        got = wait_for(f"run {run['id']} to end",
                       lambda: client.get(f"/api/runs/{run['id']}").json(),
                       lambda got: got["status"] in ("completed", "failed", "aborted"), WAIT_S)
        assert got["status"] == "completed", got
        assert got["summary"]["io"]["backend"] == "udp"
        assert got["summary"]["io"]["address"] == f"{plant.host}:{plant.port}"
        timing = wait_for("the loop's timing of the rig I/O",
                          lambda: client.get("/api/rig").json()["loop_timing"],
                          lambda timing: timing.get("io"), WAIT_S)
        assert timing["io"]["backend"] == "udp" and timing["io"]["connected"] is True
        assert timing["io"]["faults"] == []
