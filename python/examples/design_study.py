"""The paper's series hybrid from Python: Figure 9's energies for the sound design and
the paper's optimum (Table 5), and Figures 7 and 8 drawn with matplotlib.

Run from the repository's root with the package installed (and matplotlib):

    target/python-venv/bin/pip install matplotlib
    target/python-venv/bin/python python/examples/design_study.py [OUT_DIR]

It prints the table of REPRODUCTION.md's "Section 4 and Figure 9" for these two sets and
writes figure7.png (speeds and accumulator over the UDDS) and figure8.png (input, output
and regenerated power) into OUT_DIR (default: the current folder).
"""

import os
import sys

import shhs

DESIGNS = {
    "sound": None,
    "table 5": "models/shhs-table5.params",
}


def figure9(results):
    rows = [
        ("E_in, prime mover shaft (kJ)", lambda s: s["final_integrals_SI"]["E_in"] / 1e3, "{:,.0f}"),
        ("E_out, traction motor shaft (kJ)", lambda s: s["final_integrals_SI"]["E_out"] / 1e3, "{:,.0f}"),
        ("eta_EE = E_out/E_in", lambda s: 100 * s["ratios"]["eta_EE"], "{:.1f} %"),
        ("R_E, regenerated (kJ)", lambda s: s["final_integrals_SI"]["R_E"] / 1e3, "{:,.0f}"),
        ("B_E, braking at the wheels (kJ)", lambda s: s["final_integrals_SI"]["B_E"] / 1e3, "{:,.0f}"),
        ("eta_RE = R_E/B_E", lambda s: 100 * s["ratios"]["eta_RE"], "{:.1f} %"),
        ("trace miss, RMS (m/s)", lambda s: s["trace_miss_m_per_s"]["rms"], "{:.2f}"),
    ]
    names = list(results)
    print(f"{'quantity':36}" + "".join(f"{n:>12}" for n in names))
    for label, value, fmt in rows:
        cells = "".join(f"{fmt.format(value(results[n].summary)):>12}" for n in names)
        print(f"{label:36}{cells}")


def main(out_dir="."):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = {}
    for name, params in DESIGNS.items():
        m = shhs.load("models/shhs.shhs", params=params)
        results[name] = m.simulate(cycle="udds", every="1 s")
    figure9(results)

    df = results["sound"].to_pandas()
    t = df.index
    fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    a.plot(t, df["v_ref"] * 3.6, label="cycle (v_ref)", lw=1.0)
    a.plot(t, df["v"] * 3.6, label="vehicle (v)", lw=1.0)
    a.set_ylabel("speed (km/h)")
    a.legend(loc="upper right")
    b.plot(t, df["p_acc"] / 1e6, color="tab:red", lw=1.0)
    b.set_ylabel("accumulator pressure (MPa)")
    b.set_xlabel("time (s)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.suptitle("Figure 7 — the sound design over the UDDS")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "figure7.png"), dpi=120)

    fig, ax = plt.subplots(figsize=(9, 4))
    for column, label in [("P_in", "input (prime mover)"), ("P_out", "output (traction motor)"),
                          ("P_regen", "regenerated (into the accumulator)")]:
        ax.plot(t, df[column] / 1e3, label=label, lw=0.9)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("power (kW)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    ax.set_title("Figure 8 — powers of the sound design over the UDDS")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "figure8.png"), dpi=120)
    print(f"wrote {os.path.join(out_dir, 'figure7.png')} and figure8.png")


if __name__ == "__main__":
    main(*sys.argv[1:])
