"""Hostile input to ``coop-drake control`` and ``hardware-sim`` (issue 25): cases replayed by :mod:`hostile`.

The LCM cases run on real loopback LCM (UDP multicast, ttl=0), each on its own port and
channel prefix. Where a case needs the other end of the wire, the test plays it with a
real LCM publisher in a thread (:class:`_Peer`): a controller answering hardware-sim's
status with (bad) commands, or another controller already commanding the channels.
"""

from __future__ import annotations

import fcntl
import itertools
import math
import os
import re
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status
from hostile import Case, CommandProcess, check_ids, replay
from pydrake.lcm import DrakeLcm

from coop_drake.app import exit_codes
from coop_drake.app.hardware.control_log import HARDWARE_LOGGED_SIGNALS, STREAM_CHUNK

_PORTS = itertools.count(9100 + (os.getpid() % 400) * 8)
SCENARIO = Path(__file__).resolve().parents[1] / "models" / "scenarios" / "two_iiwa_box.yaml"
URL_FORMS = r"; accepted: udpm://GROUP:PORT\?ttl=N"


def _url() -> str:
    return f"udpm://239.255.76.67:{next(_PORTS)}?ttl=0"


# --- the other end of the wire, played by the test -----------------------------------------

#: The peers started by the running test (stopped after it: see the autouse fixture).
_PEERS: dict[str, _Peer] = {}


class _Peer:
    """A thread on real LCM playing the other end of a case's wire.

    ``answer(i, status, count)`` (if given) answers each status message of arm i
    (``PREFIX IIWA_STATUS_<arm>``) with the bytes it returns on ``PREFIX IIWA_COMMAND_<arm>``
    (None: nothing); ``publish(peer)`` (if given) is called about every millisecond and returns
    (channel, bytes) pairs to send. Records the statuses it saw (wall time, arm, utime) and
    counts the messages on the command channels (``commands_seen``)."""

    ARMS = ("left", "right")

    def __init__(self, url: str, prefix: str, answer=None, publish=None):
        self.lcm = DrakeLcm(url)
        self.prefix = prefix
        self.answer, self.publish = answer, publish
        self.count = 0
        self.statuses: list[tuple[float, int, int]] = []
        self.speeds: list[float] = []  # per status, its largest joint speed
        self.sent: list[tuple[float, int, int, bool]] = []  # (wall, arm, utime answered, good)
        self.commands_seen = 0
        for i, arm in enumerate(self.ARMS):
            self.lcm.Subscribe(f"{prefix}IIWA_STATUS_{arm}", lambda data, i=i: self._on_status(i, data))
            self.lcm.Subscribe(f"{prefix}IIWA_COMMAND_{arm}", self._on_command)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_status(self, i: int, data: bytes) -> None:
        try:
            status = lcmt_iiwa_status.decode(data)
        except ValueError:  # (a case's own garbage on the status channel)
            return
        self.statuses.append((time.monotonic(), i, status.utime))
        self.speeds.append(max(abs(v) for v in status.joint_velocity_estimated) if status.num_joints else 0.0)
        if self.answer is not None:
            self.count += 1
            reply = self.answer(i, status, self.count)
            if reply is not None:
                data, good = reply
                self.lcm.Publish(f"{self.prefix}IIWA_COMMAND_{self.ARMS[i]}", data)
                self.sent.append((time.monotonic(), i, status.utime, good))

    def _on_command(self, data: bytes) -> None:
        self.commands_seen += 1

    def _run(self) -> None:
        end = time.monotonic() + 60
        next_publish = time.monotonic()
        while not self._stop.is_set() and time.monotonic() < end:
            self.lcm.HandleSubscriptions(1)
            while self.lcm.HandleSubscriptions(0):  # every message waiting
                pass
            now = time.monotonic()
            if self.publish is not None and now >= next_publish:  # about every millisecond
                next_publish = max(next_publish + 1e-3, now - 0.01)
                for channel, data in self.publish(self):
                    self.lcm.Publish(f"{self.prefix}{channel}", data)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(10)


@pytest.fixture(autouse=True)
def _stop_peers():
    yield
    for peer in _PEERS.values():
        peer.stop()
    _PEERS.clear()


def _command(n: int = 7, tau=None, utime: int = 0) -> bytes:
    c = lcmt_iiwa_command()
    c.utime, c.num_joints, c.joint_position = utime, 0, []
    c.joint_torque = [0.0] * n if tau is None else [float(x) for x in tau]
    c.num_torques = len(c.joint_torque)
    return c.encode()


def _bad_then_good(bad, arm: int = 0, good_first: int = 0, bad_count: int = 100):
    """An ``answer``: zero torques, except arm ``arm``'s answers from its ``good_first``-th
    status on, ``bad_count`` of them: ``bad(status)`` (bytes)."""
    seen = [0, 0]

    def answer(i, status, count):
        seen[i] += 1
        if i == arm and good_first < seen[i] <= good_first + bad_count:
            return bad(status), False
        return _command(utime=status.utime), True
    return answer


def _torque(j: int, value: float):
    def bad(status):
        tau = [0.0] * 7
        tau[j] = value
        return _command(tau=tau, utime=status.utime)
    return bad


def _peer_file(url: str, prefix: str, answer=None, publish=None):
    """A case 'file' whose writing starts a :class:`_Peer` on ``url`` / ``prefix``."""
    def start(path: Path) -> None:
        path.write_text(f"the other end of the wire: {url} {prefix}\n")
        _PEERS[str(path.parent)] = _Peer(url, prefix, answer, publish)
    return start


def _sim_case(case_id: str, answer, message: str, *, after=None, slow: bool = True) -> Case:
    """hardware-sim (0.1 s of simulated time) against a controller played by the test that
    sends ``answer``'s commands: it must hold on the bad ones (one line on stderr naming the
    channel and field), then run on the good ones and complete (exit 0)."""
    url, prefix = _url(), f"H{os.getpid()}_{case_id.replace('-', '_')}_"
    return Case(case_id, ("hardware-sim", "two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix,
                          "--duration", "0.1", "--command-timeout", "2"),
                exit_codes.COMPLETED, rf"^coop-drake hardware-sim: {prefix}{message}; holding$",
                files={"peer.txt": _peer_file(url, prefix, answer)}, after=after, seconds=20, slow=slow)


def _held_while_bad(folder: Path) -> None:
    """While the peer sent bad commands, hardware-sim held the plant: the status timestamps
    it published stopped advancing within a few steps of the first bad command, and the
    joint speeds they report are zero (braked)."""
    peer = _PEERS[str(folder)]
    bad = [s for s in peer.sent if not s[3]]
    assert len(bad) >= 50, f"only {len(bad)} bad commands sent"
    first_bad, last_bad = bad[0][0], bad[-1][0]
    first_utime = bad[0][2]
    # the second half of the bad commands' time (a loaded machine may apply the first ones late)
    during = [(u, v) for (w, _, u), v in zip(peer.statuses, peer.speeds) if (first_bad + last_bad) / 2 < w <= last_bad]
    assert during, "no status while the commands were bad"
    # held: at most 20 steps past the first bad command (not held: 100 steps or more)
    assert max(u for u, _ in during) <= first_utime + 20_000, (first_utime, during[-1])
    assert max(v for _, v in during) == 0.0  # and stopped
    assert max(peer.speeds) > 0.0  # (it moved before)
    assert max(u for (_, _, u) in peer.statuses) >= 90_000  # and ran to its duration once they were good


def _foreign_commands():
    """A ``publish``: another controller commanding the left arm at about 1 kHz."""
    data = _command()
    return lambda peer: [("IIWA_COMMAND_left", data)]


def _garbage_status():
    return lambda peer: [("IIWA_STATUS_left", b"\x00garbage")]


def _status(q, utime: int, n: int = 7) -> lcmt_iiwa_status:
    """An iiwa status at rest at positions ``q`` (its first ``n``)."""
    m = lcmt_iiwa_status()
    m.utime, m.num_joints = utime, n
    m.joint_position_measured = [float(x) for x in q[:n]]
    for f in ("joint_velocity_estimated", "joint_position_commanded", "joint_position_ipo",
              "joint_torque_measured", "joint_torque_commanded", "joint_torque_external"):
        setattr(m, f, [0.0] * n)
    return m


def _hardware(fault=None, intruder: bool = False, commands_before: int = 40):
    """A ``publish``: two_iiwa_box's hardware at rest at its initial configuration (status and
    zero F/T at about 1 kHz); once the controller has sent ``commands_before`` commands,
    ``fault(i, utime, q)`` -> (status, F/T) replaces arm i's messages, and with ``intruder``
    another controller's commands on the left arm's channel come as well."""
    from coop_drake.config.scenario import load_scenario
    from coop_drake.plant.initial_configuration import solve_initial_configuration

    q = solve_initial_configuration(load_scenario("two_iiwa_box")).q_arms
    state = {"cycle": 0, "faulty": False}
    intruding = _command()

    def publish(peer):
        state["cycle"] += 1
        utime = 1000 * state["cycle"]
        state["faulty"] = state["faulty"] or peer.commands_seen >= commands_before
        out = []
        for i, arm in enumerate(_Peer.ARMS):
            status, ft = _status(q[i], utime), lcmt_force_torque()
            ft.timestamp = utime
            if state["faulty"] and fault is not None:
                status, ft = fault(i, utime, q[i])
            out += [(f"IIWA_STATUS_{arm}", status.encode()), (f"FORCE_TORQUE_{arm}", ft.encode())]
        if state["faulty"] and intruder:
            out.append(("IIWA_COMMAND_left", intruding))
        return out
    return publish


def _fault(arm: int, *, n: int = 7, joint: int | None = None, value: float = 0.0, fz: float = 0.0,
           jump: int = 0):
    """A fault of :func:`_hardware` on arm ``arm``: ``n`` joints in its status, joint ``joint``'s
    position set to ``value``, ``fz`` in its F/T message, every timestamp ``jump`` µs later."""
    def fault(i, utime, q):
        status, ft = _status(q, utime + jump, n if i == arm else 7), lcmt_force_torque()
        ft.timestamp = utime + jump
        if i == arm:
            if joint is not None:
                p = list(status.joint_position_measured)
                p[joint] = value
                status.joint_position_measured = p
            ft.fz = fz
        return status, ft
    return fault


def _faulty_case(case_id: str, fault, message: str) -> Case:
    """control against two_iiwa_box's hardware played by the test that turns faulty (``fault``)
    once control has sent 40 commands: it must stop commanding (exit 2) with ``message``
    ({prefix}: the case's channel prefix) and keep the log of the cycles before."""
    url, prefix = _url(), f"C{os.getpid()}_{case_id.replace('-', '_')[8:]}_"
    return Case(case_id, _control("--lcm-url", url, "--channel-prefix", prefix, "--status-timeout", "2",
                                  "--output", "{dir}/out"), exit_codes.STOPPED,
                r"^coop-drake control: stopped commanding: " + message.replace("{prefix}", prefix),
                files={"peer.txt": _peer_file(url, prefix, publish=_hardware(fault))},
                after=lambda d: _stopped_log(d / "out", "stopped: "), seconds=20)


def _nothing_in(folder: Path) -> None:
    assert list(folder.iterdir()) == [], list(folder.iterdir())


def _no_stream(out: Path) -> None:
    assert not (out / "log.stream").exists()


def _stopped_log(out: Path, status: str = "stopped: another controller is commanding on") -> None:
    """The stopped run's log.npz holds its cycles and says why it stopped (the stream is gone)."""
    from coop_drake import load_log

    log = load_log(out / "log.npz")
    assert log.status.startswith(status), log.status
    assert log.num_samples > 10 and not (out / "log.stream").exists() and (out / "timing.json").is_file()


def _locked(path: Path) -> None:
    """Holds the output folder's lock, as a running coop-drake would (until the test ends)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.pwrite(fd, b"4242\n", 0)
    _LOCKS.append(fd)


_LOCKS: list[int] = []


def _scenario_with(extra: str):
    def write(path: Path) -> None:
        path.write_text(SCENARIO.read_text() + extra)
    return write


def _control(*options: str) -> tuple[str, ...]:
    return ("control", "two_iiwa_box", *options)


_PEER_URL, _PEER_PREFIX = _url(), f"C{os.getpid()}_other_"
_GARBAGE_URL, _GARBAGE_PREFIX = _url(), f"C{os.getpid()}_garbage_"
_INTRUDER_URL, _INTRUDER_PREFIX = _url(), f"C{os.getpid()}_intruder_"

CASES = [
    # --- control: the LCM URL, refused at once, named with the accepted forms
    Case("control-url-unknown-provider", _control("--lcm-url", "notaurl://x"), exit_codes.BAD_INPUT,
         r"^coop-drake control: --lcm-url 'notaurl://x': unknown LCM provider 'notaurl'" + URL_FORMS, seconds=3),
    Case("control-url-no-provider", _control("--lcm-url", "239.255.76.67:7667"), exit_codes.BAD_INPUT,
         r"--lcm-url '239\.255\.76\.67:7667': not an LCM URL \(no PROVIDER://\)" + URL_FORMS, seconds=3),
    Case("control-url-not-multicast", _control("--lcm-url", "udpm://10.0.0.1:7667"), exit_codes.BAD_INPUT,
         r"--lcm-url 'udpm://10\.0\.0\.1:7667': 10\.0\.0\.1 is not a multicast group.*" + URL_FORMS, seconds=3),
    Case("control-url-host-name", _control("--lcm-url", "udpm://robot.local:7667"), exit_codes.BAD_INPUT,
         r"--lcm-url 'udpm://robot\.local:7667': 'robot\.local' is not an IPv4 address", seconds=3),
    Case("control-url-port-out-of-range", _control("--lcm-url", "udpm://239.255.76.67:99999?ttl=0"),
         exit_codes.BAD_INPUT, r"--lcm-url .*: port '99999' is not a number 1-65535",
         seconds=3),
    Case("control-url-bad-ttl", _control("--lcm-url", "udpm://239.255.76.67:7667?ttl=lots"), exit_codes.BAD_INPUT,
         r"option ttl='lots' is not a whole number 0-255" + URL_FORMS, seconds=3),
    Case("control-url-unknown-option", _control("--lcm-url", "udpm://239.255.76.67:7667?colour=red"),
         exit_codes.BAD_INPUT, r"unknown option 'colour' \(udpm:// knows ttl, recv_buf_size\)", seconds=3),
    Case("control-url-in-process-memq", _control("--lcm-url", "memq://"), exit_codes.BAD_INPUT,
         r"--lcm-url 'memq://': LCM provider 'memq' does not carry messages between the two processes", seconds=3),
    Case("control-url-empty", _control("--lcm-url", ""), exit_codes.BAD_INPUT,
         r"^coop-drake control: --lcm-url is empty", seconds=3),
    Case("control-url-in-scenario", ("control", "{dir}/hw.yaml"), exit_codes.BAD_INPUT,
         r"^coop-drake control: scenario 'two_iiwa_box': hardware\.lcm_url 'bogus://x': unknown LCM provider 'bogus'"
         + URL_FORMS, files={"hw.yaml": _scenario_with('hardware:\n  lcm_url: "bogus://x"\n')}),
    Case("control-url-from-environment", _control(), exit_codes.BAD_INPUT,
         r"^coop-drake control: \$LCM_DEFAULT_URL 'junk': not an LCM URL .*" + URL_FORMS,
         env={"LCM_DEFAULT_URL": "junk"}),
    # --- control: the options, before anything is loaded
    Case("control-status-timeout-nan", _control("--status-timeout", "nan"), exit_codes.BAD_INPUT,
         r"^coop-drake control: --status-timeout must be a finite number of seconds > 0, got nan", seconds=3),
    Case("control-status-timeout-negative", _control("--status-timeout", "-1"), exit_codes.BAD_INPUT,
         r"--status-timeout must be a finite number of seconds > 0, got -1", seconds=3),
    Case("control-duration-inf", _control("--duration", "inf"), exit_codes.BAD_INPUT,
         r"^coop-drake control: --duration must be a finite number of seconds > 0, got inf", seconds=3),
    Case("control-channel-prefix-too-long", _control("--channel-prefix", "P" * 50), exit_codes.BAD_INPUT,
         r"^coop-drake control: scenario 'two_iiwa_box': LCM channel 'P{50}IIWA_COMMAND_left' has 67 characters, "
         r"more than LCM's 63 .* shorten --channel-prefix"),
    Case("hardware-sim-channel-prefix-too-long", ("hardware-sim", "two_iiwa_box", "--channel-prefix", "Q" * 60),
         exit_codes.BAD_INPUT,
         r"^coop-drake hardware-sim: scenario 'two_iiwa_box': LCM channel 'Q{60}IIWA_COMMAND_left' has 77 characters"),
    Case("control-realtime-priority-1000", _control("--realtime-priority", "1000"), exit_codes.BAD_INPUT,
         r"--realtime-priority must be 1-99 \(a SCHED_FIFO priority\) or 0 for normal scheduling, got 1000", seconds=3),
    Case("control-realtime-priority-negative", _control("--realtime-priority", "-5"), exit_codes.BAD_INPUT,
         r"--realtime-priority must be 1-99 .* got -5", seconds=3),
    # --- control: the output location, checked and locked before the loop starts
    Case("control-output-is-a-file", _control("--output", "{dir}/afile"), exit_codes.OUTPUT_ERROR,
         r"^coop-drake control: output error: output folder {dir}/afile exists and is a file",
         files={"afile": "not a folder\n"}, unchanged=("afile",), seconds=3),
    Case("control-output-empty", _control("--output", ""), exit_codes.BAD_INPUT,
         r"^coop-drake control: --output is empty; give a folder", after=lambda d: _nothing_in(d), seconds=3),
    Case("control-output-below-a-file", _control("--output", "{dir}/afile/run"), exit_codes.OUTPUT_ERROR,
         r"output folder {dir}/afile/run is below {dir}/afile, which is a file", files={"afile": "x\n"},
         unchanged=("afile",), seconds=3),
    Case("control-output-log-npz-is-a-folder", _control("--output", "{dir}/out"), exit_codes.OUTPUT_ERROR,
         r"output error: {dir}/out/log\.npz is a folder", files={"out/log.npz/keep": "x\n"},
         unchanged=("out/log.npz/keep",), seconds=3),
    Case("control-output-log-stream-is-a-file", _control("--output", "{dir}/out"), exit_codes.OUTPUT_ERROR,
         r"output error: {dir}/out/log\.stream is a file", files={"out/log.stream": "x\n"},
         unchanged=("out/log.stream",), seconds=3),
    Case("control-output-in-use", _control("--output", "{dir}/out"), exit_codes.OUTPUT_ERROR,
         r"output folder {dir}/out is in use by another coop-drake run \(process 4242\)",
         files={"out/.coop-drake.lock": _locked, "out/log.npz": b"an earlier run's log"},
         unchanged=("out/log.npz",), seconds=3),
    Case("control-output-holds-a-killed-runs-stream", _control("--output", "{dir}/out"), exit_codes.OUTPUT_ERROR,
         r"^coop-drake control: output error: {dir}/out/log\.stream holds the streamed log of an earlier run that "
         r"did not end", files={"out/log.stream/header.json": '{"format": "coop_drake.log_stream/1", "signals": {}}',
                                "out/log.stream/t.npy": b"rows"},
         unchanged=("out/log.stream/header.json", "out/log.stream/t.npy"), seconds=3),
    Case("control-bad-url-keeps-earlier-log", _control("--output", "{dir}/out", "--lcm-url", "udpm://nowhere"),
         exit_codes.BAD_INPUT, r"--lcm-url 'udpm://nowhere': 'nowhere' is not an IPv4 address",
         files={"out/log.npz": b"an earlier run's log", "out/timing.json": "{}\n"},
         unchanged=("out/log.npz", "out/timing.json"), seconds=3),
    # --- control: another controller on the same channels, a malformed status
    Case("control-second-controller-refused",
         _control("--lcm-url", _PEER_URL, "--channel-prefix", _PEER_PREFIX, "--output", "{dir}/out"),
         exit_codes.STOPPED,
         rf"^coop-drake control: stopped commanding: refusing to start: another controller is commanding on "
         rf"{_PEER_PREFIX}IIWA_COMMAND_left: \d+ message\(s\) there that this process did not send",
         files={"peer.txt": _peer_file(_PEER_URL, _PEER_PREFIX, publish=_foreign_commands()),
                "out/log.npz": b"an earlier run's log", "out/timing.json": "{}\n"},
         unchanged=("out/log.npz", "out/timing.json"), after=lambda d: _no_stream(d / "out")),
    Case("control-second-controller-while-running",
         _control("--lcm-url", _INTRUDER_URL, "--channel-prefix", _INTRUDER_PREFIX, "--status-timeout", "2",
                  "--output", "{dir}/out"),
         exit_codes.STOPPED,
         rf"^coop-drake control: stopped commanding: another controller is commanding on "
         rf"{_INTRUDER_PREFIX}IIWA_COMMAND_left: \d+ message\(s\) there that this process did not send",
         files={"peer.txt": _peer_file(_INTRUDER_URL, _INTRUDER_PREFIX, publish=_hardware(intruder=True))},
         after=lambda d: _stopped_log(d / "out"), seconds=20),
    _faulty_case("control-5-joint-status", _fault(0, n=5),
                 r"bad message: {prefix}IIWA_STATUS_left: joint_position_measured has 5 entries, the arm has 7 joints"),
    _faulty_case("control-inf-position", _fault(1, joint=2, value=math.inf),
                 r"bad message: joint_position_measured\[2\] = inf \(arm 'right', joint 'iiwa_joint_3'\) in "
                 r"{prefix}IIWA_STATUS_right"),
    _faulty_case("control-nan-force", _fault(1, fz=math.nan),
                 r"bad message: fz = nan in {prefix}FORCE_TORQUE_right \(lcmt_force_torque\)"),
    _faulty_case("control-timestamp-jump", _fault(0, jump=3_600_000_000),
                 r"status timestamps jumped by 3600\.\d+ s between two complete sets .* more than the status "
                 r"timeout 2 s"),
    Case("control-malformed-status",
         _control("--lcm-url", _GARBAGE_URL, "--channel-prefix", _GARBAGE_PREFIX),
         exit_codes.STOPPED,
         rf"^coop-drake control: stopped commanding: malformed message on {_GARBAGE_PREFIX}IIWA_STATUS_left",
         files={"peer.txt": _peer_file(_GARBAGE_URL, _GARBAGE_PREFIX, publish=_garbage_status())}),
    # --- hardware-sim: the options
    Case("hardware-sim-url-unknown-provider", ("hardware-sim", "two_iiwa_box", "--lcm-url", "notaurl://x"),
         exit_codes.BAD_INPUT, r"^coop-drake hardware-sim: --lcm-url 'notaurl://x': unknown LCM provider 'notaurl'"
         + URL_FORMS,
         seconds=3),
    Case("hardware-sim-url-file-provider", ("hardware-sim", "two_iiwa_box", "--lcm-url", "file:///tmp/x.lcm?mode=w"),
         exit_codes.BAD_INPUT, r"LCM provider 'file' does not carry messages between the two processes", seconds=3),
    Case("hardware-sim-command-timeout-nan", ("hardware-sim", "two_iiwa_box", "--command-timeout", "nan"),
         exit_codes.BAD_INPUT, r"^coop-drake hardware-sim: --command-timeout must be a finite number of seconds > 0",
         seconds=3),
    Case("hardware-sim-realtime-rate-zero", ("hardware-sim", "two_iiwa_box", "--realtime-rate", "0"),
         exit_codes.BAD_INPUT, r"^coop-drake hardware-sim: --realtime-rate must be finite and > 0, got 0\.0",
         seconds=3),
    Case("hardware-sim-realtime-rate-nan", ("hardware-sim", "two_iiwa_box", "--realtime-rate", "nan"),
         exit_codes.BAD_INPUT, r"--realtime-rate must be finite and > 0, got nan", seconds=3),
    Case("hardware-sim-duration-negative", ("hardware-sim", "two_iiwa_box", "--duration", "-2"),
         exit_codes.BAD_INPUT, r"--duration must be a finite number of seconds > 0, got -2", seconds=3),
    # --- hardware-sim: bad commands make it hold, never die
    _sim_case("hardware-sim-nan-torque", _bad_then_good(_torque(3, math.nan)),
              r"IIWA_COMMAND_left: joint_torque\[3\] = nan \(iiwa_joint_4\)", slow=False),
    _sim_case("hardware-sim-inf-torque", _bad_then_good(_torque(0, -math.inf), arm=1),
              r"IIWA_COMMAND_right: joint_torque\[0\] = -inf \(iiwa_joint_1\)"),
    _sim_case("hardware-sim-5-joint-command",
              _bad_then_good(lambda s: _command(n=5, utime=s.utime)),
              r"IIWA_COMMAND_left: joint_torque has 5 entries, the arm has 7", slow=False),
    _sim_case("hardware-sim-9-joint-command",
              _bad_then_good(lambda s: _command(n=9, utime=s.utime), arm=1),
              r"IIWA_COMMAND_right: joint_torque has 9 entries, the arm has 7"),
    _sim_case("hardware-sim-beyond-effort-limit", _bad_then_good(_torque(3, 1e6)),
              r"IIWA_COMMAND_left: joint_torque\[3\] = 1e\+06 N·m is beyond iiwa_joint_4's effort limit 176 N·m"),
    _sim_case("hardware-sim-not-a-command", _bad_then_good(lambda s: b"\x00\x01garbage"),
              r"IIWA_COMMAND_left: not a lcmt_iiwa_command message \(9 bytes: .*\)"),
    _sim_case("hardware-sim-empty-message", _bad_then_good(lambda s: b""),
              r"IIWA_COMMAND_left: not a lcmt_iiwa_command message \(0 bytes: .*\)"),
    _sim_case("hardware-sim-a-status-as-command",
              _bad_then_good(lambda s: s.encode()),
              r"IIWA_COMMAND_left: not a lcmt_iiwa_command message \(\d+ bytes: .*\)"),
    _sim_case("hardware-sim-nan-while-moving", _bad_then_good(_torque(6, math.nan), good_first=50, bad_count=100),
              r"IIWA_COMMAND_left: joint_torque\[6\] = nan \(iiwa_joint_7\)", after=_held_while_bad),
]


def test_case_ids_are_unique():
    check_ids(CASES)


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    try:
        replay(case, tmp_path)
    finally:
        while _LOCKS:
            os.close(_LOCKS.pop())


@pytest.mark.slow
def test_hardware_sim_brakes_on_a_stale_command_stream_and_resumes(tmp_path):
    """Commands that stop coming on one arm (stale: nothing for --command-timeout) engage the
    brakes, naming the channel; when they come back the plant moves on to its duration."""
    from hostile import run_command

    url, prefix = _url(), f"H{os.getpid()}_stale_"
    seen = [0, 0]

    def answer(i, status, count):
        seen[i] += 1
        if i == 0 and 30 < seen[i] <= 400:  # the left arm's controller pauses
            return None
        return _command(utime=status.utime), True
    _PEERS[str(tmp_path)] = _Peer(url, prefix, answer)
    outcome = run_command(["hardware-sim", "two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix,
                           "--duration", "0.1", "--command-timeout", "0.1"], timeout=20,
                          in_subprocess=True)  # (its own interpreter: the peer's thread does not wait for its GIL)
    assert outcome.status == exit_codes.COMPLETED, outcome.stderr
    # (the right arm's too, at times: the simulated hardware waits command_window for the left's answer)
    assert re.search(rf"no command on {prefix}IIWA_COMMAND_left(, {prefix}IIWA_COMMAND_right)? for 0\.1 s: "
                     r"brakes on", outcome.stdout), outcome.stdout
    assert "every arm commanded, resuming" in outcome.stdout and "completed at t = 0.1000 s" in outcome.stdout


# --- a real control against a real hardware-sim: killed, and a second controller ------------

class _CommandListener:
    """Records the timestamps of the commands on a channel (a real LCM subscriber in a thread)."""

    def __init__(self, url: str, channel: str):
        self.lcm = DrakeLcm(url)
        self.utimes: list[int] = []
        self.lcm.Subscribe(channel, lambda data: self.utimes.append(lcmt_iiwa_command.decode(data).utime))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.lcm.HandleSubscriptions(5)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(10)


@pytest.mark.slow
def test_killed_control_keeps_its_log_and_a_second_controller_is_refused(tmp_path):
    """control with --output against a real hardware-sim: a second control on the same channels
    refuses to start (exit 2, naming the channel) without disturbing the first; the first,
    SIGKILLed in its process group, leaves a streamed log that coop_drake.load_log reads, short
    of the last command it sent by at most one stream block (STREAM_CHUNK) and a log period."""
    from coop_drake import load_log

    url, prefix = _url(), f"K{os.getpid()}_"
    common = ("two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix)
    out = tmp_path / "control"
    listener = _CommandListener(url, f"{prefix}IIWA_COMMAND_left")
    hw = CommandProcess("hardware-sim", *common, "--command-timeout", "2")
    first = CommandProcess("control", *common, "--output", str(out), "--status-timeout", "2")
    second = None
    try:
        first.wait_for("t = 1.000 s")
        second = CommandProcess("control", *common, "--output", str(tmp_path / "second"))
        assert second.finish() == exit_codes.STOPPED, (second.out[-5:], second.err[-5:])
        assert second.err[-1].startswith(f"coop-drake control: stopped commanding: refusing to start: another "
                                         f"controller is commanding on {prefix}IIWA_COMMAND_"), second.err[-3:]
        first.wait_for("t = 2.000 s")  # the first goes on, undisturbed
        assert first.proc.poll() is None, first.err[-5:]
        time.sleep(0.37)  # (somewhere in a block: the control time goes slower than the wall clock when loaded)
        first.signal(signal.SIGKILL)
        assert first.finish() == -signal.SIGKILL
        time.sleep(0.3)  # commands still on their way to the listener
    finally:
        listener.stop()
        for p in (first, second, hw):
            if p is not None:
                p.kill()
    assert not any("Traceback" in line for line in first.err + (second.err if second else []) + hw.err)
    assert (out / "log.stream").is_dir() and not (out / "log.npz").exists()
    log = load_log(out)
    assert sorted(log.signals) == sorted(HARDWARE_LOGGED_SIGNALS)
    assert log.status.startswith("unfinished: the log ends at t = ")
    last_command_t = (max(listener.utimes) - min(listener.utimes)) * 1e-6  # control time of the last cycle
    assert last_command_t >= 2.0, last_command_t  # (killed after its progress line at t = 2 s)
    lost = last_command_t - log.last_sample_time
    assert lost <= STREAM_CHUNK + 0.005 + 1e-9, f"the kill lost {lost:.4f} s of cycles"
    assert np.all(np.isfinite(log["actuation"].values))


@pytest.mark.slow
def test_control_ends_with_log_npz_on_completion_and_on_sigterm(tmp_path):
    """A completed control and a SIGTERMed one (against a real hardware-sim) each convert their
    stream into log.npz (and remove it): the simulation's signal names, units and labels, the
    status and interrupt signal as a simulation's log has them; load_log reads both."""
    from coop_drake import load_log
    from coop_drake.app.simulation import build_simulation
    from coop_drake.config.scenario import load_scenario

    url, prefix = _url(), f"E{os.getpid()}_"
    common = ("two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix, "--status-timeout", "2")
    hw = CommandProcess("hardware-sim", *common[:5], "--command-timeout", "2")
    try:
        done = CommandProcess("control", *common, "--duration", "0.5", "--output", str(tmp_path / "done"))
        assert done.finish() == exit_codes.COMPLETED, done.err[-5:]
        hw.wait_for("brakes on (status goes on")
        term = CommandProcess("control", *common, "--output", str(tmp_path / "term"))
        term.wait_for("t = 1.000 s")
        term.signal(signal.SIGTERM)
        assert term.finish() == exit_codes.interrupted(signal.SIGTERM), term.err[-5:]
    finally:
        hw.kill()
    simulated = build_simulation(load_scenario("two_iiwa_box"))
    for name, status in (("done", "completed"), ("term", "interrupted at t = ")):
        out = tmp_path / name
        assert not (out / "log.stream").exists() and (out / "timing.json").is_file()
        log = load_log(out / "log.npz")
        assert log.status.startswith(status), log.status
        assert log.interrupt_signal == (None if name == "done" else "SIGTERM")
        assert sorted(log.signals) == sorted(HARDWARE_LOGGED_SIGNALS)
        for signal_name in HARDWARE_LOGGED_SIGNALS:
            unit, labels = simulated.signal_info[signal_name]
            assert (log[signal_name].unit, log[signal_name].labels) == (unit, labels), signal_name
        assert log.num_samples >= 0.5 / 0.005 and log.first_measured_sample() == 0
    assert load_log(tmp_path / "done" / "log.npz").last_sample_time >= 0.5 - 1e-9


@pytest.mark.parametrize("url", ["udpm://", "udpm://239.255.76.67:7667?ttl=0", "udpm://239.255.76.67:7667",
                                 "udpm://239.255.76.67", "udpm://224.0.0.1:1?ttl=255",
                                 "udpm://239.255.76.67:7667?ttl=1&recv_buf_size=2097152"])
def test_every_usable_udpm_url_is_accepted(url):
    from coop_drake.app.hardware.wire import check_lcm_url, lcm_url_problem

    assert lcm_url_problem(url) is None
    assert check_lcm_url(url, "--lcm-url") == url


def test_a_panda_command_not_in_torque_mode_is_refused_naming_the_field():
    """(Drake's PandaCommandReceiver in torque mode fails a DRAKE_DEMAND on such a command.)"""
    from drake import lcmt_panda_command, lcmt_panda_status

    from coop_drake.app.hardware.hardware_sim import command_problem
    from coop_drake.plant.joint_limits import JointLimits

    limits = [JointLimits("panda", f"panda_joint{j + 1}", False, -2.8, 2.8, 2.1, 87.0) for j in range(7)]
    msg = lcmt_panda_command()
    msg.num_joint_torque, msg.joint_torque = 7, [1.0] * 7
    msg.control_mode_expected = lcmt_panda_status.CONTROL_MODE_POSITION
    assert command_problem(msg, "panda", limits, "PANDA_COMMAND_panda") == (
        f"PANDA_COMMAND_panda: control_mode_expected = {lcmt_panda_status.CONTROL_MODE_POSITION}, the arm runs in "
        f"torque mode (CONTROL_MODE_TORQUE = {lcmt_panda_status.CONTROL_MODE_TORQUE})")
    msg.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
    assert command_problem(msg, "panda", limits, "PANDA_COMMAND_panda") is None
    msg.joint_torque = [1.0] * 6 + [-87.5]
    assert command_problem(msg, "panda", limits, "PANDA_COMMAND_panda") == (
        "PANDA_COMMAND_panda: joint_torque[6] = -87.5 N·m is beyond panda_joint7's effort limit 87 N·m")


def test_run_control_checks_an_output_path_before_it_sends_anything(tmp_path):
    """The Python API: run_control(loop, output=PATH) checks (and locks) PATH itself, before
    the loop listens or sends; a file there is an OutputError naming it."""
    from coop_drake.app.hardware.control import build_control, run_control
    from coop_drake.config.scenario import load_scenario
    from coop_drake.errors import OutputError

    url, prefix = _url(), f"A{os.getpid()}_"
    listener = _CommandListener(url, f"{prefix}IIWA_COMMAND_left")
    try:
        loop = build_control(load_scenario("two_iiwa_box"), lcm_url=url, channel_prefix=prefix)
        (tmp_path / "afile").write_text("x")
        with pytest.raises(OutputError, match=r"output folder .*afile exists and is a file"):
            run_control(loop, 0.1, output=str(tmp_path / "afile"))
        time.sleep(0.2)
    finally:
        listener.stop()
    assert listener.utimes == []
