//! The series hybrid's right-hand side (models/shhs.shhs) written by hand, as an engineer
//! would write it in Rust: named intermediate quantities, parameter-only values computed
//! once per parameter set. It takes the same run-time unknowns as the generated code (the
//! four-way junction's loop and the regeneration line's), so the two compute the same
//! function: `runtime` benchmarks one against the other, and a test checks they agree.

use shhs_compiler::equations::StateSpace;
use shhs_runtime::map::{Map, Part};
use std::sync::Arc;

/// Parameter-only values, from one parameter vector.
pub struct Shhs {
    m_veh: f64,
    c_oil: f64,
    r_leak: f64,
    r_hose: f64,
    v_use: f64,
    v_a: f64,
    p0: f64,
    gamma: f64,
    d_mp: f64,
    d_tm: f64,
    d_rp: f64,
    b: f64,
    i_fd: f64,
    r_w: f64,
    w_eff: f64,
    w_max: f64,
    k_e: f64,
    k_i: f64,
    k_open: f64,
    k_b: f64,
    e_b: f64,
    soc_min: f64,
    soc_max: f64,
    w_idle: f64,
    // valves: (G_open, p_crack, G_leak, dp_w); nrv3's and nrv1's flows are unknowns
    nrv2: (f64, f64, f64, f64),
    makeup: (f64, f64, f64, f64),
    relief: (f64, f64, f64, f64),
    pfcv_area: f64,
    pfcv_rho: f64,
    pfcv_lin: f64,
    pfcv_leak: f64,
    g: f64,
    slope: f64,
    f_r: f64,
    k_r: f64,
    drag: f64,
    v_wind: f64,
    v_eps: f64,
    fuel: Arc<Map>,
    p_cavitation: f64,
}

/// A valve's opening: nothing below the cracking pressure, the conductance coming in
/// over the width along a smooth step that is exactly 0 and 1 outside it; leakage always.
fn valve((g, p_c, leak, w): (f64, f64, f64, f64), dp: f64) -> f64 {
    let over = dp - p_c;
    let u = over / w;
    let (a, b) = (
        (-1.0 / u.max(1e-3)).exp(),
        (-1.0 / (1.0 - u).max(1e-3)).exp(),
    );
    g * over * a / (a + b) + leak * dp
}

fn smooth_step(x: f64, w: f64) -> f64 {
    0.5 * (1.0 + (x / w).tanh())
}

impl Shhs {
    pub fn new(ss: &StateSpace, p: &[f64]) -> Shhs {
        let q = |n: &str| {
            p[ss.param_index(n)
                .unwrap_or_else(|| panic!("no parameter {n}"))]
        };
        let m_veh = q("m") + 4.0 * q("J_w") / (q("r_w") * q("r_w"));
        let d = q("d_hose");
        let r_hose = q("hose1.L") * q("hose1.mu") * 128.0 / (std::f64::consts::PI * d.powi(4));
        let gamma = q("acc.gamma");
        Shhs {
            m_veh,
            c_oil: q("V_oil") / q("beta"),
            r_leak: q("R_leak"),
            r_hose,
            v_use: q("V_a") * (1.0 - (q("P0") / q("p_max")).powf(1.0 / 1.4)),
            v_a: q("V_a"),
            p0: q("P0"),
            gamma,
            d_mp: q("D_mp"),
            d_tm: q("D_tm"),
            d_rp: q("D_rp"),
            b: q("B"),
            i_fd: q("i_fd"),
            r_w: q("r_w"),
            w_eff: q("w_eff"),
            w_max: q("w_max"),
            k_e: q("k_e"),
            k_i: q("k_i"),
            k_open: q("k_open"),
            k_b: q("k_b"),
            e_b: q("e_b"),
            soc_min: q("soc_min"),
            soc_max: q("soc_max"),
            w_idle: q("w_idle"),
            nrv2: (q("G_nrv"), q("p_crack"), q("nrv2.G_leak"), q("nrv2.dp_w")),
            makeup: (
                q("G_makeup"),
                q("makeup.p_crack"),
                q("makeup.G_leak"),
                q("makeup.dp_w"),
            ),
            relief: (
                q("G_relief"),
                q("p_relief"),
                q("relief.G_closed"),
                q("relief.dp_w"),
            ),
            pfcv_area: q("A_valve") * q("pfcv.Cd"),
            pfcv_rho: q("pfcv.rho"),
            pfcv_lin: 2.0 * q("pfcv.dp_lin") / q("pfcv.rho"),
            pfcv_leak: q("pfcv.G_leak"),
            g: q("car.g"),
            slope: (0.01 * q("car.grade")).atan().sin(),
            f_r: q("f_r"),
            k_r: q("car.k_r"),
            drag: 0.5 * q("car.rho_air") * q("C_x") * q("A_f"),
            v_wind: q("car.v_wind"),
            v_eps: q("car.v_eps"),
            fuel: ss.dag.maps[0].data.clone(),
            // Folded into the equations as a number: read from the graph.
            p_cavitation: ss
                .graph
                .params
                .iter()
                .find(|p| p.name == "p_cavitation")
                .and_then(|p| p.value.value_with(&|_| None))
                .expect("the model's p_cavitation"),
        }
    }

    /// dx/dt from the states `x`, the cycle's speed `v_ref` and the unknowns `z`
    /// (nrv3's flow, the four-way pressure, nrv1's drop, hose 3's flow).
    #[inline(never)]
    pub fn rhs(&self, x: &[f64], v_ref: f64, z: &[f64], dx: &mut [f64]) {
        let s = self;
        let (q_nrv3, p_4w, dp_nrv1, q_hose3) = (z[0], z[1], z[2], z[3]);
        // Vehicle and accumulator.
        let v = x[2] / s.m_veh;
        let w_tm = s.i_fd * (v / s.r_w);
        let e = v_ref - v;
        // The driver's demand: a speed command above the cycle's (PI on the error).
        let d = s.k_e * e + s.k_i * x[5];
        let soc = x[4] / s.v_use;
        let p_acc = if x[4] >= 0.0 {
            s.p0 * (s.v_a / (s.v_a - x[4])).powf(s.gamma)
        } else {
            s.p0 * (1.0 + x[4] * (s.gamma * 1e3) / s.v_a)
        };
        let (p_mp, p_tm, p_rp) = (x[0] / s.c_oil, x[1] / s.c_oil, x[3] / s.c_oil);
        // The accumulator-centric controller.
        let braking = smooth_step(-d - s.e_b, 0.05);
        let low = 1.0 - smooth_step(soc - s.soc_min, 0.02);
        let w_lim = s.w_eff + (s.w_max - s.w_eff) * (d / 2.0).clamp(0.0, 1.0).max(low);
        let v_cmd = (v_ref + d).max(0.0);
        let w_pm = (s.d_tm * s.i_fd / s.r_w * v_cmd / s.d_mp)
            .max(0.0)
            .min(w_lim)
            * (1.0 - braking);
        let opening =
            ((s.k_open * d).clamp(0.0, 1.0) * smooth_step(soc - s.soc_min, 0.02)).clamp(0.0, 1.0);
        let f_demand = s.m_veh * s.k_b * (-d - s.e_b).max(0.0);
        let f_regen_max = s.d_rp * p_acc.max(1e6) * s.i_fd / s.r_w;
        let x_regen = (f_demand / f_regen_max).clamp(0.0, 1.0) * smooth_step(s.soc_max - soc, 0.02);
        let hold = smooth_step(0.01 - v_ref, 0.005) * smooth_step(0.5 - v, 0.1);
        let f_brake = ((f_demand - f_regen_max * x_regen).max(0.0) + 2e3 * hold).max(0.0);
        // Valves.
        let dp_pfcv = p_acc - dp_nrv1 - p_4w;
        let a = 2.0 * dp_pfcv / s.pfcv_rho;
        let q_pfcv = s.pfcv_area * opening * (a / (s.pfcv_lin * s.pfcv_lin + a * a).sqrt().sqrt())
            + s.pfcv_leak * dp_pfcv;
        let q_relief = valve(s.relief, p_4w);
        let q_relief_open = valve((s.relief.0, s.relief.1, 0.0, s.relief.3), p_4w);
        let q_makeup = valve(s.makeup, -p_tm);
        let q_nrv2 = valve(s.nrv2, p_rp - q_hose3 * s.r_hose - p_acc);
        // Shaft and wheels.
        let x_rp = x_regen.clamp(0.0, 1.0);
        let t_shaft = s.d_tm * p_tm - s.b * w_tm - s.b * w_tm - s.d_rp * x_rp * p_rp;
        let p_wheel = s.i_fd * t_shaft * (v / s.r_w);
        let tanh_v = (v / s.v_eps).tanh();
        let f_road = s.g * s.m_veh * (s.f_r * tanh_v + s.k_r * v)
            + s.drag * (s.v_wind + v) * (s.v_wind + v).abs();
        let f_slope = s.g * s.m_veh * s.slope;
        let t_pm = s.d_mp * p_mp + s.b * w_pm;
        dx[0] = -(p_mp / s.r_leak) + (s.d_mp * w_pm - q_nrv3);
        dx[1] = -(s.d_tm * w_tm) - p_tm / s.r_leak + q_makeup + (q_nrv3 + q_pfcv - q_relief);
        dx[2] = -f_slope - tanh_v * f_brake - f_road + s.i_fd * t_shaft / s.r_w;
        dx[3] = -(p_rp / s.r_leak) + (w_tm * (s.d_rp * x_rp) - q_hose3);
        dx[4] = q_nrv2 - q_pfcv;
        dx[5] = e.clamp(-5.0, 5.0);
        dx[6] = w_pm * t_pm;
        dx[7] = w_tm * (s.d_tm * p_tm - s.b * w_tm);
        dx[8] = p_acc * q_nrv2;
        dx[9] = (-p_wheel).max(0.0) + v * (tanh_v * f_brake);
        dx[10] = v * (tanh_v * f_brake);
        dx[11] = v * f_road + v * f_slope;
        dx[12] = e * e;
        dx[13] = s.fuel.eval(Part::Value, w_pm.max(s.w_idle), t_pm.max(0.0))
            * smooth_step(w_pm - 0.5 * s.w_idle, 5.0);
        dx[14] = v;
        dx[15] = q_relief_open;
        dx[16] = smooth_step(s.p_cavitation - p_mp.min(p_tm).min(p_rp), 0.01e5);
    }
}
