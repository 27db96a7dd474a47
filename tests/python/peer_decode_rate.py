"""Decode-only rate of velodyne_decoder 3.1 on the real captures of tests/fixtures, for the
side-by-side comparison with `cargo bench --bench decode_vlp16`.

usage: peer_decode_rate.py   (run with the Python of tests/python/requirements.txt)

Packets are read into memory first; the timed loop is velodyne_decoder's
StreamDecoder over them (best of 15 runs).
"""

import os
import time

import velodyne_decoder as vd

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures", "velodyne")


def main():
    for name, model in [("vlp16_dual.pcap", vd.Model.VLP16), ("hdl32e_gprmc.pcap", vd.Model.HDL32E)]:
        packets = [(t, bytes(d)) for t, d in vd.util.iter_pcap(os.path.join(DATA, name)) if len(d) == vd.PACKET_SIZE]
        config = vd.Config(model=model, min_range=0.0, max_range=1e9)

        def run():
            decoder = vd.StreamDecoder(config)
            n = 0
            for t, d in packets:
                r = decoder.decode(t, d, False)
                if r is not None:
                    n += len(r[1])
            r = decoder.finish(False)
            if r is not None:
                n += len(r[1])
            return n

        points = run()
        best = min(_timed(run) for _ in range(15))
        print(f"{name}: {points} points, best {best * 1e3:.2f} ms, {points / best / 1e6:.1f} Mpts/s")


def _timed(f):
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
