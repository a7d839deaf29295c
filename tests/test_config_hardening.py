"""Issue #12 bugs 5 and 8: hostile YAML and values that defeat safety are refused."""
import signal
import time

import pytest

from hexapod.drivers.calibration import (Calibration, CalibrationError, load_calibration,
                                         save_calibration)
from hexapod.firmware_py.config import ConfigError, default_config_path, load_robot_config


def _bomb(levels=9):
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, levels):
        lines.append("a%d: &a%d [%s]" % (i, i, ",".join(["*a%d" % (i - 1)] * 9)))
    return "\n".join(lines) + "\n"


def _bounded(fn, seconds=5):
    """Run fn; a hang is a failure (SIGALRM), not a stuck test run."""
    def alarm(signum, frame):
        raise TimeoutError("hung for %d s" % seconds)
    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    t0 = time.monotonic()
    try:
        fn()
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return time.monotonic() - t0


def test_bug5_alias_bomb_in_the_calibration_file_is_refused_at_once(tmp_path):
    path = tmp_path / "cal.yaml"
    path.write_text(_bomb())
    assert len(path.read_bytes()) < 800

    def load():
        with pytest.raises(CalibrationError, match="alias"):
            load_calibration(str(path))
    assert _bounded(load) < 1.0


def test_bug5_alias_bomb_in_the_robot_config_is_refused_at_once(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text(open(default_config_path()).read() + "\n" + _bomb().replace("a0:", "x0:"))

    def load():
        with pytest.raises(ConfigError, match="alias"):
            load_robot_config(str(path))
    assert _bounded(load) < 2.0


def _variant(tmp_path, old, new):
    text = open(default_config_path()).read()
    assert old in text
    path = tmp_path / "robot.yaml"
    path.write_text(text.replace(old, new, 1))
    return str(path)


def test_bug8_duplicate_key_is_an_error(tmp_path):
    path = _variant(tmp_path, "  rate_hz: 100\n", "  rate_hz: 100\n  rate_hz: 1000\n")
    with pytest.raises(ConfigError, match="duplicate key 'rate_hz'"):
        load_robot_config(path)


@pytest.mark.parametrize("old,new,needle", [
    ("command_ttl_s: 0.5 ", "command_ttl_s: 60 ", "loop.command_ttl_s"),
    ("command_ttl_max_s: 1.0", "command_ttl_max_s: 60", "loop.command_ttl_max_s"),
    ("battery_low_v: 6.6", "battery_low_v: 0", "supervisor.battery_low_v"),
    ("tilt_sit_deg: 40", "tilt_sit_deg: 90", "supervisor.tilt_sit_deg"),
    ("tilt_sit_deg: 40", "tilt_sit_deg: 25", "supervisor.tilt_crouch_deg"),
    ("rated_turn_pitch_deg: 4 ", "rated_turn_pitch_deg: 40 ", "supervisor.rated_turn_pitch"),
    ("imu_fault_ticks: 5", "imu_fault_ticks: 100000", "supervisor.imu_fault_ticks"),
    ("imu_fault_ticks: 5", "imu_fault_ticks: 80", "supervisor.imu_fault_ticks"),
    ("  rate_hz: 100\n", "  rate_hz: 1000\n", "loop.rate_hz"),
])
def test_bug8_values_that_defeat_safety_are_refused(tmp_path, old, new, needle):
    with pytest.raises(ConfigError) as err:
        load_robot_config(_variant(tmp_path, old, new))
    assert any(p.startswith(needle) for p in err.value.problems), err.value.problems


@pytest.mark.parametrize("text,needle", [
    ("", "empty calibration file"),
    ("# nothing\n", "empty calibration file"),
    ("servo_offsets: {19: 3}\nschema_version: 1\n", "not a servo id 1..18"),
    ("servo_offsets: {1: 3}\n", "schema_version: missing"),
])
def test_bug8_bad_calibration_files_are_refused(tmp_path, text, needle):
    path = tmp_path / "cal.yaml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=needle):
        load_calibration(str(path))


def test_bug8_a_truncated_calibration_file_is_refused(tmp_path):
    path = str(tmp_path / "cal.yaml")
    save_calibration(path, Calibration(servo_offsets={i: i for i in range(1, 19)}))
    text = open(path).read()
    assert load_calibration(path).offset(18) == 18
    for cut in (text.index("servo_offsets"), text.index("  12:"), text.index("complete")):
        with open(path, "w") as fh:
            fh.write(text[:cut])
        with pytest.raises(CalibrationError):
            load_calibration(path)
