"""Every YAML key reaches the code that uses it (one source per setting).

1. Changing any single value in ``config/muto.yaml`` changes the built ``RobotConfig``
   (no key is validated and then dropped, none is shadowed by a default in code).
2. Every field of every config section is read somewhere outside the config
   module (no setting that nothing uses), and the firmware has no ``getattr``
   fallback on a config object.
3. The controller's sections (loop, gait, posture, attitude, supervisor,
   touchdown, ground_model) are wrapped so that reads are recorded, and scripted runs of the
   controller and the service loop read every one of their fields (2 only checks
   that some code reads an attribute of that name).
"""
import ast
import copy
import dataclasses
import os

import numpy as np
import pytest

from hexapod.firmware_py import config as C
from hexapod.firmware_py.schema import Map

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE_DIRS = ("firmware_py", "drivers", "hal", "sim_hal", "tools")


def _flat(obj):
    """A comparable, hashable-free snapshot of a config object."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _flat(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [_flat(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _flat(v) for k, v in obj.items()}
    return obj


#: values changed as a whole (a single element alone would break a cross-check)
WHOLE = {("imu", "chip_to_body"): [[[0, 1, 0], [-1, 0, 0], [0, 0, 1]]]}


def _leaves(d, path=()):
    """(path, value) of every scalar in the YAML document (lists: every element)."""
    if path in WHOLE:
        yield path, d
    elif isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _leaves(v, path + (i,))
    else:
        yield path, d


def _set(d, path, value):
    for p in path[:-1]:
        d = d[p]
    d[path[-1]] = value


def _spec_at(path):
    """The schema spec that checks the YAML value at ``path``."""
    spec = C.SCHEMA
    for p in path:
        if isinstance(spec, Map):
            spec = spec.required[p] if p in spec.required else spec.optional[p][0]
        else:
            spec = spec.item
    return spec


def _candidates(path, value):
    if path in WHOLE:
        return WHOLE[path]
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, int):
        return [value + 1, value - 1, -value, value + 100]
    if isinstance(value, float):
        return [value * 1.05 + 0.001, value * 0.95 - 0.001, value + 1.0]
    if isinstance(value, str):
        spec = _spec_at(path)
        return [c for c in spec.choices if c != value] if spec.choices else [value + "x"]
    return []


#: a value that is valid only together with another one (a cross check of config.py)
REQUIRES = {("ground_model", "enabled"): {("touchdown", "enabled"): True}}

RAW = C.load_yaml_dict()
BASE = _flat(C.parse_robot_config(copy.deepcopy(RAW), source="/robot/muto.yaml"))
LEAVES = [p for p, _ in _leaves(RAW) if p != ("schema_version",)]


@pytest.mark.parametrize("path", LEAVES, ids=[".".join(map(str, p)) for p in LEAVES])
def test_every_yaml_value_changes_the_config(path):
    value = RAW
    for p in path:
        value = value[p]
    tried = []
    for cand in _candidates(path, value):
        if cand == value:
            continue
        d = copy.deepcopy(RAW)
        _set(d, path, cand)
        for other, v in REQUIRES.get(path, {}).items():
            _set(d, other, v)
        try:
            cfg = C.parse_robot_config(d, source="/robot/muto.yaml")
        except C.ConfigError as exc:
            tried.append((cand, str(exc).splitlines()[-1]))
            continue
        assert _flat(cfg) != BASE, "%s: %r -> %r changed nothing" % (path, value, cand)
        return
    pytest.fail("no valid change of %s found: %s" % (".".join(map(str, path)), tried))


def _attribute_reads():
    """Attribute names read anywhere in the source, config.py excluded."""
    names = set()
    for folder in SOURCE_DIRS:
        for base, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if not f.endswith(".py"):
                    continue
                path = os.path.join(base, f)
                if path.endswith(os.path.join("firmware_py", "config.py")):
                    continue
                tree = ast.parse(open(path, encoding="utf-8").read(), path)
                for node in ast.walk(tree):
                    if isinstance(node, ast.Attribute):
                        names.add(node.attr)
                    elif isinstance(node, ast.keyword) and node.arg:
                        names.add(node.arg)           # dataclasses.replace(x, field=...)
    return names


SECTION_CLASSES = (list(C.SECTIONS.values()) + list(C.OPTIONAL_SECTIONS.values())
                   + list(C.HARDWARE_SECTIONS.values()))


def test_every_setting_is_read_by_some_code():
    reads = _attribute_reads()
    unused = ["%s.%s" % (cls.__name__, f.name) for cls in SECTION_CLASSES
              for f in dataclasses.fields(cls) if f.name not in reads]
    assert unused == []


def test_every_setting_is_declared_once_with_its_yaml_key():
    for cls in SECTION_CLASSES:
        keys = [f.metadata.get("key") for f in dataclasses.fields(cls)]
        assert None not in keys, cls.__name__          # every field comes from the YAML
        assert len(set(keys)) == len(keys), cls.__name__


def test_no_getattr_fallbacks_on_config_objects():
    """``getattr(cfg..., "x", default)`` would be a second, silent default."""
    offenders = []
    for folder in SOURCE_DIRS:
        for base, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if not f.endswith(".py"):
                    continue
                path = os.path.join(base, f)
                tree = ast.parse(open(path, encoding="utf-8").read(), path)
                for node in ast.walk(tree):
                    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                            and node.func.id == "getattr" and len(node.args) == 3):
                        src = ast.unparse(node.args[0]) if hasattr(ast, "unparse") else ""
                        if "cfg" in src or "config" in src or src.startswith("g."):
                            offenders.append("%s:%d %s" % (path, node.lineno, src))
    assert offenders == []


# --------------------------------------------------------------------------- read at run time

class _Recorder:
    """A config section that records which of its fields are read."""

    def __init__(self, section, name, log):
        object.__setattr__(self, "_section", section)
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_log", log)

    def __getattr__(self, field):
        self._log.add((self._name, field))
        return getattr(self._section, field)


CONTROLLER_SECTIONS = ("loop", "gait", "posture", "attitude", "supervisor", "touchdown",
                       "ground_model")


def _recording(cfg, log):
    return dataclasses.replace(cfg, **{n: _Recorder(getattr(cfg, n), n, log)
                                       for n in CONTROLLER_SECTIONS})


def _read_back(s, k):
    """The joints as a read-back would give them: the sitting pose while disarmed, the
    commanded pose on the feet every 25th tick (the servos follow)."""
    if s.mode in ("disarmed", "calibrating"):
        return s.params.q_sit
    return np.array(s.q_cmd) if k % 25 == 0 else None


def _scripted_run(cfg, ticks, tilt_from=1000, tilt_to=1700, battery_lost=1800, tilt_deg=33.0,
                  foot_lost_from=None, foot_edge_from=None):
    """Arm, walk, a 33 deg tilt (a roof pitch beyond the rating), a foot that lands early
    (ground higher), a foot that finds no ground for a moment (it searches, the body leans
    away), a lost battery reading, a failed leg: every branch that reads a setting.
    ``tilt_deg`` 50: a support plane no roof has (sit down, in place).
    ``foot_lost_from``: from this tick foot 0 never touches (a search to the end of the
    leg's and the body's travel). ``foot_edge_from``: from this tick foot 0 touches down
    but reads open in stance (an edge line: lost, the feet in the air go back down)."""
    import math
    from hexapod.firmware_py import controller as ctl, gait
    from hexapod.firmware_py.commands import Command
    from hexapod.hal.types import ImuSample
    s = ctl.init_controller(cfg)
    g = 9.80665
    for k in range(ticks):
        t = k * cfg.dt
        th = math.radians(tilt_deg) if tilt_from < k < tilt_to else 0.0
        u = gait.swing_progress(s.gp, s.gs)
        contacts = (u < 0) | (u > 0.7)            # swing feet touch down early
        if 540 <= k < 580:
            contacts[0] = u[0] < 0                # ... but foot 0 finds nothing: a search
        if foot_lost_from is not None and k >= foot_lost_from:
            contacts[0] = False
        if foot_edge_from is not None and k >= foot_edge_from and u[0] < 0:
            contacts[0] = False
        smp = ctl.Sample(t=t, imu=ImuSample(t=t, accel=np.array([0.0, g * math.sin(th),
                                                                 g * math.cos(th)]),
                                            gyro=np.zeros(3), mag=np.array([0.0, 20.0, -40.0])),
                         voltage=None if k > battery_lost else 8.0, joints=_read_back(s, k),
                         contacts=contacts)
        cmd = (Command(mode="arm", t=t) if k == 0 else
               Command(mode="fail_leg", leg=1, t=t) if k == ticks - 400 else Command(vy=0.06, t=t))
        ctl.step(s, smp, cmd, cfg.dt)


def test_every_controller_setting_is_read_when_the_controller_runs():
    """Stronger than the name check above: the controller's sections, wrapped so that
    every field read is recorded, over scripted runs of the fuzzy and the baseline arm
    (with the magnetometer, touch-down, and touch-down with the ground model on) and one
    service loop tick."""
    from hexapod.firmware_py.service import loop
    from hexapod.hal.fake import fake_hal
    base = C.load_robot_config()
    log = set()
    arms = (base.with_touchdown(enabled=True),
            base.with_touchdown(enabled=True).with_ground_model(enabled=True),
            dataclasses.replace(base.with_arm(controller="baseline"),
                                attitude=dataclasses.replace(base.attitude, use_mag=True)))
    for cfg in arms:
        _scripted_run(_recording(cfg, log), 2600)
    _scripted_run(_recording(base, log), 1400, tilt_deg=50.0)
    # no ground under foot 0, deeper than the leg and the body can go (max_depth beyond)
    _scripted_run(_recording(base.with_touchdown(enabled=True, max_depth=0.1), log), 1000,
                  foot_lost_from=600)
    # (the five-leg switch comes ticks - 400 in: after foot 0 is lost, at ~680)
    _scripted_run(_recording(base.with_touchdown(enabled=True), log), 1300, foot_edge_from=600)
    hc = loop.HalController(fake_hal(initial=np.zeros((6, 3))), _recording(base, log),
                            lambda t: None)
    hc.tick(0.0, 0.01)
    unread = ["%s.%s" % (n, f.name) for n in CONTROLLER_SECTIONS
              for f in dataclasses.fields(getattr(base, n)) if (n, f.name) not in log]
    assert unread == []
