#!/usr/bin/env python3
# 200 (or N) Halton designs over Table 4's box: the flagship forward and backward per design,
# their verdicts (limits on the CSV samples, trace) and eta_EE, into a JSON file.
# Usage: scripts/halton-backward-vs-forward.py N out.json (after cargo build --release).
import json, subprocess, sys, csv, os, tempfile
def halton(i, b):
    f, r = 1.0, 0.0
    while i > 0:
        f /= b; r += f * (i % b); i //= b
    return r
N = int(sys.argv[1]); out = sys.argv[2]
box = [("V_a", 8, 20, "L"), ("D_mp", 6, 14, "cc/rev"), ("D_tm", 8, 68, "cc/rev"), ("P0", 6, 15, "MPa")]
exe = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "target", "release", "shhs")
rows = []
for k in range(1, N + 1):
    vals = [lo + (hi - lo) * halton(k, b) for (n, lo, hi, u), b in zip(box, [2, 3, 5, 7])]
    sets = sum([["--set", "%s=%.6g%s" % (n, v, u)] for (n, lo, hi, u), v in zip(box, vals)], [])
    res = {"k": k, "design": vals}
    for mode in ["fwd", "bwd"]:
        csvp = os.path.join(tempfile.gettempdir(), "halton-%d-%d-%s.csv" % (os.getpid(), k, mode))
        args = [exe, "simulate", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "shhs.shhs"), "--format", "json", "-o", csvp] + sets + (["--backward"] if mode == "bwd" else [])
        p = subprocess.run(args, capture_output=True, text=True)
        try:
            d = json.loads(p.stdout)
        except Exception:
            res[mode] = {"error": p.stderr[-300:]}; continue
        r = list(csv.reader(open(csvp)))
        h = [c.split(" ")[0] for c in r[0]]
        col = lambda n: [float(x[h.index(n)]) for x in r[1:] if not x[0].startswith("#")]
        lim = max(col("p_motor")) <= 40e6 and max(col("p_acc")) <= 40e6 and min(col("V_oil_acc")) >= 1e-6 and min(col("p_low")) >= -0.7e5
        os.remove(csvp)
        e = d["final_integrals_SI"]
        m = {"eta": d["ratios"]["eta_EE"], "E_in": e["E_in"], "fuel": e["fuel"], "complete": d["complete"], "limits": lim, "wall": d["wall_seconds"]}
        if mode == "fwd":
            m["miss_rms"] = d["trace_miss_m_per_s"]["rms"] if d["trace_miss_m_per_s"] else None
            m["feasible"] = d["complete"] and lim and m["miss_rms"] is not None and m["miss_rms"] <= 0.894
        else:
            # The studies' rule: the speed lost while short, RMS, within the EPA's bound.
            m["short"] = d["shortfall"]["seconds"]
            m["lost_rms"] = d["shortfall"]["speed_lost_rms_m_per_s"]
            m["feasible"] = d["complete"] and lim and m["lost_rms"] <= 0.894
        res[mode] = m
    rows.append(res)
    with open(out, "w") as f: json.dump(rows, f)
    print(k, res.get("fwd", {}).get("feasible"), res.get("bwd", {}).get("feasible"), flush=True)

# The summary: verdicts that agree, taken apart, and the rank correlation of eta_EE.
def spearman(a, b):
    ra = [sorted(a).index(v) for v in a]
    rb = [sorted(b).index(v) for v in b]
    m = (len(a) - 1) / 2
    num = sum((x - m) * (y - m) for x, y in zip(ra, rb))
    den = (sum((x - m) ** 2 for x in ra) * sum((y - m) ** 2 for y in rb)) ** 0.5
    return num / den if den else float("nan")
ok = [x for x in rows if "eta" in x["fwd"] and "eta" in x["bwd"]]
agree = lambda f: sum(f(x["fwd"], "fwd") == f(x["bwd"], "bwd") for x in ok)
print("designs", len(ok))
print("whole verdict agrees", agree(lambda m, _: m["feasible"]))
print("trace verdict agrees", agree(lambda m, mode: (m["miss_rms"] or 99) <= 0.894 if mode == "fwd" else m["lost_rms"] <= 0.894))
print("trace: forward follows", sum((x["fwd"]["miss_rms"] or 99) <= 0.894 for x in ok), "backward", sum(x["bwd"]["lost_rms"] <= 0.894 for x in ok))
print("limits: forward keep", sum(x["fwd"]["limits"] for x in ok), "backward", sum(x["bwd"]["limits"] for x in ok))
both = [x for x in ok if x["fwd"]["feasible"] and x["bwd"]["feasible"]]
print("both feasible", len(both), "spearman eta there", spearman([x["fwd"]["eta"] for x in both], [x["bwd"]["eta"] for x in both]) if len(both) > 2 else None)
print("limit verdict agrees", agree(lambda m, _: m["limits"]))
print("spearman eta", spearman([x["fwd"]["eta"] for x in ok], [x["bwd"]["eta"] for x in ok]))
