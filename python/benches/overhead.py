"""What a call of `Model.simulate` costs beyond the integration it runs.

1,000 calls on models/examples/rc.shhs; each call's wall time from Python against the
integration's own wall time as the Rust core measured it (`summary["wall_seconds"]`),
and the same run through the library without Python (`cargo bench`'s figures are of
the integrator alone). Run from the repository's root with the package installed:

    target/python-venv/bin/python python/benches/overhead.py
"""

import statistics
import time

import shhs


def main(calls=1000):
    m = shhs.load("models/examples/rc.shhs")
    m.simulate(t_end="10 s")  # warm
    total, inner = [], []
    for _ in range(calls):
        t0 = time.perf_counter()
        r = m.simulate(t_end="10 s")
        total.append(time.perf_counter() - t0)
        inner.append(r.summary["wall_seconds"])
    over = [a - b for a, b in zip(total, inner)]
    rows = len(r.time)
    print(f"{calls} calls of simulate on rc.shhs ({rows} rows × {len(r.columns)} columns)")
    print(f"  per call: {statistics.median(total) * 1e6:.1f} µs median, of which "
          f"integration {statistics.median(inner) * 1e6:.1f} µs")
    print(f"  overhead beyond the integration: {statistics.median(over) * 1e6:.1f} µs median, "
          f"{sorted(over)[int(0.9 * calls)] * 1e6:.1f} µs at the 90th percentile")


if __name__ == "__main__":
    main()
