"""``hexapod bench bus``: bytes per full servo update and the time to encode one.

Encoding = model radians (6, 3) -> clamp, sign / zero / offset, round, six 0x41
frames (``JointCodec.encode_update``), i.e. everything the driver does per
tick except the write. With ``--emulator`` the full ``write_joint_targets``
is also timed through real pyserial into the pty board emulator (host-side
call time, not wire time; the wire time at the configured baud rate is
reported separately). JSON output with ``--json``.

Run: ``hexapod bench bus --json`` (or ``python -m hexapod.tools.bench_bus``).
"""
import argparse
import json
import sys
import time
from typing import Optional


def register(bsub: "argparse._SubParsersAction") -> None:
    b = bsub.add_parser("bus", help="servo bus: bytes per full update, encode time per update")
    b.add_argument("--updates", type=int, default=20000, help="updates to time (default 20000)")
    b.add_argument("--emulator", action="store_true",
                   help="also time full writes through pyserial into the pty board emulator")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--json", action="store_true", help="JSON output")
    b.set_defaults(func=run)


def run_bus_bench(cfg, updates: int = 20000, seed: int = 0, emulator: bool = False) -> dict:
    import dataclasses

    import numpy as np

    from hexapod.drivers import muto_protocol as P
    from hexapod.drivers.muto_board import JointCodec
    from hexapod.firmware_py import kinematics as kin
    rng = np.random.default_rng(seed)
    codec = JointCodec(cfg)
    q0 = kin.standing_joint_angles(cfg)
    qs = q0 + rng.uniform(-0.3, 0.3, size=(updates, 6, 3))
    times = np.empty(updates)
    nbytes = set()
    clamped = 0
    for i in range(updates):
        t0 = time.perf_counter()
        data, _, cl, _ = codec.encode_update(qs[i], cfg.dt)
        times[i] = time.perf_counter() - t0
        nbytes.add(len(data))
        clamped += int(cl.sum())
    frames = P.StreamDecoder().feed(data)
    n = nbytes.pop() if len(nbytes) == 1 else sorted(nbytes)
    rep = {
        "benchmark": "bus",
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "updates": updates,
        "frames_per_update": len(frames),
        "frame": "0x%02X" % frames[0].addr,
        "bytes_per_update": n,
        "baudrate": cfg.board.baudrate,
        "wire_time_ms": round(n * 10 / cfg.board.baudrate * 1e3, 3) if isinstance(n, int) else None,
        "inter_frame_gap_s": cfg.board.inter_frame_gap,
        "encode_median_us": round(float(np.median(times)) * 1e6, 2),
        "encode_p99_us": round(float(np.percentile(times, 99)) * 1e6, 2),
        "clamped_joints_total": clamped,
        "seed": seed,
    }
    if emulator:
        from hexapod.drivers.emulate_board import BoardEmulator
        from hexapod.drivers.muto_board import MutoBoard, MutoServoBus
        nogap = dataclasses.replace(cfg, board=dataclasses.replace(cfg.board, inter_frame_gap=0.0))
        k = min(updates, 500)
        with BoardEmulator() as emu:
            board = MutoBoard(nogap, port=emu.device)
            bus = MutoServoBus(nogap, board)
            wt = np.empty(k)
            written = 0
            for i in range(k):
                t0 = time.perf_counter()
                written += bus.write_joint_targets(qs[i], cfg.dt).bytes_written
                wt[i] = time.perf_counter() - t0
                time.sleep(0.001)      # let the emulator thread drain the pty
            deadline = time.monotonic() + 5
            while emu.bytes_received < written and time.monotonic() < deadline:
                time.sleep(0.01)
            board.close()
            rep["emulator"] = {
                "writes": k,
                "write_call_median_us": round(float(np.median(wt)) * 1e6, 1),
                "write_call_p99_us": round(float(np.percentile(wt, 99)) * 1e6, 1),
                "bytes_written": written,
                "bytes_received_by_emulator": emu.bytes_received,
                "frames_received": emu.frames_received,
                "inter_frame_gap_s": 0.0,
            }
    return rep


def run(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    from hexapod.tools.cli import CommandError
    if args.updates < 1:
        raise CommandError("--updates must be >= 1")
    rep = run_bus_bench(load_robot_config(args.config), args.updates, args.seed, args.emulator)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print("%s bytes per full update (%d x %s frames, %.2f ms at %d baud); encode median "
              "%.1f us, p99 %.1f us" % (rep["bytes_per_update"], rep["frames_per_update"],
                                        rep["frame"], rep["wire_time_ms"] or 0, rep["baudrate"],
                                        rep["encode_median_us"], rep["encode_p99_us"]))
        if "emulator" in rep:
            e = rep["emulator"]
            print("through pyserial + pty emulator: write call median %.1f us, %d/%d bytes "
                  "received" % (e["write_call_median_us"], e["bytes_received_by_emulator"],
                                e["bytes_written"]))
    return 0


def main(argv: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(prog="bench_bus")
    sub = p.add_subparsers()
    register(sub)
    p.add_argument("--config", default=None)
    args = p.parse_args(["bus"] + list(sys.argv[1:] if argv is None else argv))
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
