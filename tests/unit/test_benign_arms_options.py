"""The reference's benign options and the delay link (issue 19 item 1).

Encoder noise is bounded peak-to-peak and repeats with its seed; the state
bits show the arm as it was ``state_lag_cycles`` cycles ago; a motion command
is acknowledged no sooner than its latency; bad serve options are one line;
the delay link keeps the byte order and adds at least its latency.
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from reference_impl import engine as eng
from reference_impl.delay_link import DelayLink
from reference_impl.kinematics import Kinematics
from reference_impl.models import load_model
from reference_impl.server import ServeError, _validate_options, main

CMD_CYCLE_S = 0.002
NOISE_RAD = 1e-4
READS = 200


def _engine(**options) -> eng.Engine:
    model = load_model("six_axis")
    return eng.Engine(
        model,
        Kinematics(model),
        cmd_cycle_s=CMD_CYCLE_S,
        options=eng.ArmOptions(**options),
    )


def test_noise_is_bounded_peak_to_peak_and_repeats_with_its_seed() -> None:
    first = _engine(feedback_noise_rad=NOISE_RAD, seed=5)
    reads = np.array([first.feedback_joint() for _ in range(READS)])
    spread = reads.max(axis=0) - reads.min(axis=0)
    assert np.all(spread <= NOISE_RAD)
    assert np.all(spread > NOISE_RAD / 2), "the noise should use its range"
    again = _engine(feedback_noise_rad=NOISE_RAD, seed=5)
    assert np.array_equal(reads, [again.feedback_joint() for _ in range(READS)])
    other = _engine(feedback_noise_rad=NOISE_RAD, seed=6)
    assert not np.array_equal(reads[0], other.feedback_joint())


def test_cartesian_feedback_is_the_kinematics_of_the_noisy_joints() -> None:
    noisy = _engine(feedback_noise_rad=NOISE_RAD, seed=1)
    poses = [noisy.feedback_cartesian()[0][:3, 3] for _ in range(20)]
    assert np.ptp(np.array(poses), axis=0).max() > 0
    quiet = _engine()
    assert quiet.feedback_joint() == quiet.feedback_joint()


def test_state_bits_lag_by_the_cycles_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    lag_cycles = 3
    lag_s = lag_cycles * CMD_CYCLE_S
    arm = _engine(state_lag_cycles=lag_cycles)  # no servo thread: our clock
    clock = [100.0]
    monkeypatch.setattr(eng.time, "monotonic", lambda: clock[0])
    assert arm.state_bits() == 0
    clock[0] += CMD_CYCLE_S
    switched_on = clock[0]
    assert arm.servo_on().code == eng.OK
    assert arm.state_bits() == 0, "shown at once"
    clock[0] = switched_on + lag_s - CMD_CYCLE_S / 10
    assert arm.state_bits() == 0, "shown before the lag"
    clock[0] = switched_on + lag_s
    assert arm.state_bits() == eng.BIT_SERVO


def test_no_lag_shows_the_bits_at_once() -> None:
    arm = _engine()
    arm.servo_on()
    assert arm.state_bits() == eng.BIT_SERVO


def test_a_motion_is_acknowledged_no_sooner_than_its_latency() -> None:
    latency_s = 10 * CMD_CYCLE_S
    arm = _engine(ack_latency_s=latency_s)
    arm.servo_on()
    arm.set_speed_joint(10)
    t0 = time.monotonic()
    reply = arm.move_ptp_joint(arm.home(), relative=False)
    assert reply.code == eng.OK
    assert time.monotonic() - t0 >= latency_s


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ((float("nan"), 0.0, 0, 0), "--feedback-noise-rad nan"),
        ((1.0, 0.0, 0, 0), "above"),
        ((0.0, -1.0, 0, 0), "--ack-latency-ms -1"),
        ((0.0, 0.0, -2, 0), "--state-lag-cycles -2"),
        ((0.0, 0.0, 0, 2**32), "--seed 4294967296"),
    ],
)
def test_bad_options_are_refused_with_a_message(options, message) -> None:
    with pytest.raises(ServeError, match=message):
        _validate_options(*options)


def test_bad_option_is_one_line_and_exit_2(capsys: pytest.CaptureFixture) -> None:
    assert main(["--state-lag-cycles", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--state-lag-cycles -1" in err


def _echo_server() -> tuple[socket.socket, int]:
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            while data := conn.recv(4096):
                conn.sendall(data)

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


def test_the_link_delays_and_keeps_the_order() -> None:
    latency_ms, jitter_ms = 5.0, 3.0
    server, port = _echo_server()
    link = DelayLink("127.0.0.1", port, latency_ms, jitter_ms, seed=3)
    link.start()
    try:
        with socket.create_connection(("127.0.0.1", link.port)) as client:
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sent = b"".join(bytes([i]) * 10 for i in range(50))
            t0 = time.monotonic()
            for i in range(50):
                client.sendall(sent[10 * i : 10 * i + 10])
            received = b""
            while len(received) < len(sent):
                received += client.recv(4096)
            elapsed_s = time.monotonic() - t0
    finally:
        link.stop()
        server.close()
    assert received == sent
    assert elapsed_s >= 2 * latency_ms / 1000.0
