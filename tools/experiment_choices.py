"""The experiments' choices the command line shows, without importing the simulator.

``hexapod`` loads every command module's ``register`` on each invocation (on the robot,
too: ``tools/robot_side.py``), so what ``--feet``, ``--footholds`` and the sweep's grid
offer lives here, standard library only; ``tools/experiments.py`` and ``tools/sweep.py``
use the same objects.

* ``FEET`` -- the foot sensor models of ``--feet``: ``clean`` (the simulator's clean
  contacts, what ``hexapod sim`` uses without ``--feet``), ``fsr``, ``switch``.
* ``FOOTHOLD_SOURCES`` -- the ``--footholds`` choices. **Adding a foothold source is one
  entry here**: a ``FootholdChoice`` with its factory ``f(sim, cfg) -> FootholdSource``
  (import what it needs inside the factory) and the config arm it needs (``configure``).
* the sweep's default grid (``tools/sweep.py``).
"""
from typing import Any, Callable, Dict, Optional

FEET = ("clean", "fsr", "switch")

class FootholdChoice:
    """One ``--footholds`` choice (an entry of ``FOOTHOLD_SOURCES``).

    help      -- the one-line description for ``--help``;
    note      -- written into the result's notes (None: none);
    source    -- ``f(sim, cfg) -> FootholdSource`` built on each run's simulator with the
                 run's config (None: the controller's own, i.e. the plane gait unless
                 ``configure`` turns on something of the controller's);
    configure -- ``f(cfg) -> cfg``: the config arm the choice needs (e.g. touch-down
                 detection on), applied once before the runs (None: unchanged);
    report    -- ``f(source) -> dict`` of extra per-run keys from the source after the
                 run (``source`` is None if the runner never built it).

    Adding a source is one entry in ``FOOTHOLD_SOURCES``.
    """

    def __init__(self, help: str, note: Optional[str] = None,
                 source: Optional[Callable[[Any, Any], Any]] = None,
                 configure: Optional[Callable[[Any], Any]] = None,
                 report: Optional[Callable[[Any], Dict[str, Any]]] = None):
        self.help, self.note, self.source = help, note, source
        self.configure, self.report = configure, report


def _oracle(part: str) -> Callable[[Any, Any], Any]:
    def make(sim: Any, cfg: Any) -> Any:
        from hexapod.tools.foothold_oracle import OracleFootholds
        return OracleFootholds(sim, part=part)
    return make


def _oracle_report(src: Any) -> Dict[str, Any]:
    return {"oracle_max_dz_mm": round(src.max_abs_dz * 1e3, 1) if src is not None else 0.0}


FOOTHOLD_SOURCES: Dict[str, FootholdChoice] = {
    "plane": FootholdChoice("the controller as it is: every foot on the stance plane"),
    "contact": FootholdChoice(
        "touch-down detection with the simulated foot contact sensors (touchdown.enabled, "
        "firmware_py/touchdown.py)",
        note="footholds=contact: touch-down detection with the simulated foot contact "
             "sensors (touchdown.enabled); the Muto has none",
        configure=lambda cfg: cfg.with_touchdown(enabled=True)),
    "model": FootholdChoice(
        "the ground model (firmware_py/ground_model.py) with touch-down detection and the "
        "simulated foot contact sensors (touchdown.enabled, ground_model.enabled)",
        note="footholds=model: the ground model learns facets of the roof from the "
             "touch-downs of the simulated foot contact sensors and flies each swing to "
             "the ground it expects (touchdown.enabled, ground_model.enabled); the Muto "
             "has no foot sensors",
        configure=lambda cfg: cfg.with_touchdown(enabled=True).with_ground_model(
            enabled=True)),
    "oracle": FootholdChoice(
        "DIAGNOSTIC, feet placed on the true simulated surface, swing feet following it "
        "with the true body pose (a map: more than foot contact sensing gives, "
        "tools/foothold_oracle.py)",
        note="footholds=oracle: DIAGNOSTIC, the feet are placed on the true simulated "
             "surface and swing feet follow it with the true body pose: a map, more than "
             "touch-down detection gives; the robot has no foot contact sensing",
        source=_oracle("residual"), report=_oracle_report),
    "oracle-slope": FootholdChoice(
        "DIAGNOSTIC, stance plane tilted to the true local ground slope",
        note="footholds=oracle-slope: DIAGNOSTIC, the stance plane is tilted to the "
             "best-fit plane of the true simulated surface under the feet (a perfect "
             "ground-slope estimate)",
        source=_oracle("plane"), report=_oracle_report),
}


FOOTHOLDS = tuple(FOOTHOLD_SOURCES)

# ------------------------------------------------------------ the sweep's grid (tools/sweep.py)

DEFAULT_RIDGES = (10.0, 20.0, 30.0, 45.0)              # change of direction, deg
DEFAULT_VALLEYS = (135.0, 150.0, 165.0, 175.0)         # dihedral, deg
DEFAULT_STEPS = (-30.0, -20.0, -10.0, -5.0, 5.0, 10.0, 20.0, 30.0)   # mm, negative: down
ROOFS = ("level", "4/12")
CROSSINGS = {"straight": 0.0, "oblique": 45.0}         # start yaw, deg
DEFAULT_REPRESENTATIVE = "ridge30-level-straight"
