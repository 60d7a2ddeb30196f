"""Codec cost per call [µs], message path and 500 Hz path, in one run (a benchmark, not a test).

    python benchmarks/codec_throughput.py [--json]

Message path: ``encode_lowcmd(make_lowcmd(...))``, ``decode_lowcmd``, ``decode_lowstate``,
``encode_lowstate(make_lowstate(...))``. 500 Hz path (the same bytes, no message objects):
``encode_lowcmd_motors``, ``decode_lowcmd_motors`` / ``check_lowcmd``, ``decode_lowstate_values``
(the Go2 bridge) / ``decode_lowstate_motors`` (the controller),
``encode_lowstate_fields``. 12 motors set, as the controller and the twin do.
"""

from __future__ import annotations

import argparse
import json
import timeit

from firmware_bridge.codecs.unitree_go import (
    IMUState_,
    check_lowcmd,
    decode_lowcmd,
    decode_lowcmd_motors,
    decode_lowstate,
    decode_lowstate_motors,
    decode_lowstate_values,
    encode_lowcmd,
    encode_lowcmd_motors,
    encode_lowstate,
    encode_lowstate_fields,
    make_lowcmd,
    make_lowstate,
)


def _us(fn, n: int) -> float:
    return min(timeit.repeat(fn, number=n, repeat=3)) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    q, dq, kp, kd, tau = [0.1] * 12, [0.0] * 12, [20.0] * 12, [0.5] * 12, [1.0] * 12
    imu = {"quaternion": (1.0, 0.0, 0.0, 0.0), "gyroscope": (0.01, 0.0, 0.0),
           "accelerometer": (0.0, 0.0, 9.81), "rpy": (0.0, 0.0, 0.0)}
    feet = (40, 41, 42, 43)
    cmd_bytes = encode_lowcmd_motors(q, dq, kp, kd, tau)
    state_bytes = encode_lowstate_fields(q, dq, tau, **imu, foot_force=feet, foot_force_est=feet)
    n = 2000
    pairs = {
        "lowcmd_encode": (
            lambda: encode_lowcmd(make_lowcmd(q, dq, kp, kd, tau)),
            lambda: encode_lowcmd_motors(q, dq, kp, kd, tau)),
        "lowcmd_decode": (lambda: decode_lowcmd(cmd_bytes), lambda: decode_lowcmd_motors(cmd_bytes)),
        "lowcmd_check": (lambda: decode_lowcmd(cmd_bytes), lambda: check_lowcmd(cmd_bytes)),
        "lowstate_encode": (
            lambda: encode_lowstate(make_lowstate(q, dq, tau, imu_state=IMUState_(**imu),
                                                  foot_force=feet, foot_force_est=feet)),
            lambda: encode_lowstate_fields(q, dq, tau, **imu, foot_force=feet,
                                           foot_force_est=feet)),
        "lowstate_decode": (lambda: decode_lowstate(state_bytes),
                            lambda: decode_lowstate_values(state_bytes)),
        "lowstate_decode_controller": (lambda: decode_lowstate(state_bytes),
                                       lambda: decode_lowstate_motors(state_bytes)),
    }
    res: dict[str, float] = {}
    for name, (message_path, fast_path) in pairs.items():
        res[f"{name}_message_us"] = _us(message_path, n)
        res[f"{name}_500hz_us"] = _us(fast_path, n)
        res[f"{name}_speedup"] = res[f"{name}_message_us"] / res[f"{name}_500hz_us"]
    # one 2 ms cycle of the twin stack: the twin encodes a state and decodes a command, the Go2
    # bridge checks both, the controller decodes the state and encodes a command
    cycle_message = (res["lowstate_encode_message_us"] + res["lowcmd_decode_message_us"]
                     + res["lowstate_decode_message_us"] + res["lowcmd_check_message_us"]
                     + res["lowstate_decode_message_us"] + res["lowcmd_encode_message_us"])
    cycle_fast = (res["lowstate_encode_500hz_us"] + res["lowcmd_decode_500hz_us"]
                  + res["lowstate_decode_500hz_us"] + res["lowcmd_check_500hz_us"]
                  + res["lowstate_decode_controller_500hz_us"] + res["lowcmd_encode_500hz_us"])
    res["stack_cycle_message_us"] = cycle_message
    res["stack_cycle_500hz_us"] = cycle_fast
    res["stack_share_of_core_at_500Hz_message"] = cycle_message * 500e-6
    res["stack_share_of_core_at_500Hz_500hz"] = cycle_fast * 500e-6
    print(json.dumps(res, indent=2) if args.json else
          "\n".join(f"{k}: {v:.3g}" for k, v in res.items()))


if __name__ == "__main__":
    main()
