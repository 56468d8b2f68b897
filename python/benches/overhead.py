"""What a call of `Model.simulate` costs beyond the same run made from Rust.

1,000 calls of `m.simulate(t_end="10 s")` on models/examples/rc.shhs, set beside 1,000
runs of the same compiled model through the library without Python
(`examples/simulate_loop.rs`: `simulate::run_compiled` and the summary, as the package
calls them), in one run of this script: Rust, Python, Rust again, so that a machine
busier in one half shows as a difference between the two Rust loops. Run from the
repository's root with the package installed and the example built:

    cargo build --release --example simulate_loop
    target/python-venv/bin/python python/benches/overhead.py
"""

import statistics
import subprocess
import time

import shhs

MODEL, T_END = "models/examples/rc.shhs", 10


def rust_loop(calls):
    """Each run's wall time (s) of the Rust loop."""
    done = subprocess.run(["target/release/examples/simulate_loop", MODEL, str(calls), str(T_END)],
                          check=True, capture_output=True, text=True)
    return [float(line) * 1e-6 for line in done.stdout.split()]


def python_loop(m, calls):
    total = []
    for _ in range(calls):
        t0 = time.perf_counter()
        m.simulate(t_end=f"{T_END} s")
        total.append(time.perf_counter() - t0)
    return total


def show(name, xs):
    xs = sorted(xs)
    return (f"{name}: mean {statistics.fmean(xs) * 1e6:6.1f} µs, median {statistics.median(xs) * 1e6:6.1f} µs, "
            f"90th percentile {xs[int(0.9 * len(xs))] * 1e6:6.1f} µs")


def main(calls=1000):
    m = shhs.load(MODEL)
    r = m.simulate(t_end=f"{T_END} s")  # warm
    before = rust_loop(calls)
    python = python_loop(m, calls)
    after = rust_loop(calls)
    rust = before + after
    print(f"{calls} calls of simulate on rc.shhs ({len(r.time)} rows × {len(r.columns)} columns), per call:")
    print("  " + show("Rust, before", before))
    print("  " + show("Rust, after ", after))
    print("  " + show("Python      ", python))
    over = statistics.fmean(python) - statistics.fmean(rust)
    print(f"  Python beyond Rust: {over * 1e6:.1f} µs per call on the mean "
          f"(1,000 calls: {sum(python) * 1e3:.1f} ms against {sum(rust) / 2 * 1e3:.1f} ms), "
          f"{(statistics.median(python) - statistics.median(rust)) * 1e6:.1f} µs on the median")


if __name__ == "__main__":
    main()
