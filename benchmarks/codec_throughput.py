"""Codec cost: CRC, LowCmd_ encode, LowState_ decode per call [µs] (a benchmark, not a test).

    python benchmarks/codec_throughput.py [--json]
"""

from __future__ import annotations

import argparse
import json
import timeit

from firmware_bridge.codecs.unitree_go import (
    decode_lowstate,
    encode_lowcmd,
    encode_lowstate,
    make_lowcmd,
    make_lowstate,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cmd = make_lowcmd()
    state_bytes = encode_lowstate(make_lowstate())
    n = 2000
    res = {
        "lowcmd_encode_us": timeit.timeit(lambda: encode_lowcmd(cmd), number=n) / n * 1e6,
        "lowstate_decode_us": timeit.timeit(lambda: decode_lowstate(state_bytes), number=n) / n * 1e6,
    }
    res["share_of_core_at_1kHz_cmd_plus_state"] = (res["lowcmd_encode_us"] + res["lowstate_decode_us"]) * 1e-3
    print(json.dumps(res, indent=2) if args.json else "\n".join(f"{k}: {v:.3g}" for k, v in res.items()))


if __name__ == "__main__":
    main()
