//! MPC: Wang's tutorial plant as the golden case, constraints against an independent
//! projected-gradient solution, closed loops, and the quarter car's predictions checked by
//! simulating the plant.

mod common;

use approx::assert_abs_diff_eq;
use common::QuarterCar;
use controllers::Controller;
use controllers::mpc::{
    LinearOutput, LtiModel, Mpc, MpcConfig, MpcConfigError, MpcInput, MpcPath, MpcSolverConfig,
    discretize_zoh,
};
use nalgebra::{DMatrix, DVector};

/// Wang's tutorial plant: a double integrator sampled at 1 s.
fn wang_model() -> LtiModel {
    LtiModel {
        a: DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
        b: DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        d: None,
    }
}

fn wang_config() -> MpcConfig {
    MpcConfig {
        np: 20,
        nc: 4,
        ru: 0.2,
        qy: 1.0,
        ..MpcConfig::default()
    }
}

/// Independent construction of Wang's augmented model and of F, Φ (no feedthrough).
fn wang_f_phi(
    model: &LtiModel,
    np: usize,
    nc: usize,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (am, bm, cm) = (&model.a, &model.b, &model.c);
    let (n, m, q) = (am.nrows(), bm.ncols(), cm.nrows());
    let mut a = DMatrix::<f64>::zeros(n + q, n + q);
    let mut b = DMatrix::<f64>::zeros(n + q, m);
    let mut c = DMatrix::<f64>::zeros(q, n + q);
    for i in 0..n {
        for j in 0..n {
            a[(i, j)] = am[(i, j)];
        }
        for j in 0..m {
            b[(i, j)] = bm[(i, j)];
        }
    }
    let cam = cm * am;
    let cbm = cm * bm;
    for i in 0..q {
        for j in 0..n {
            a[(n + i, j)] = cam[(i, j)];
        }
        a[(n + i, n + i)] = 1.0;
        for j in 0..m {
            b[(n + i, j)] = cbm[(i, j)];
        }
        c[(i, n + i)] = 1.0;
    }
    let mut f = DMatrix::zeros(np * q, n + q);
    let mut phi = DMatrix::zeros(np * q, nc * m);
    for i in 1..=np {
        let ai = a.pow((i) as u32);
        f.view_mut(((i - 1) * q, 0), (q, n + q))
            .copy_from(&(&c * ai));
        for j in 0..nc.min(i) {
            let blk = &c * a.pow((i - 1 - j) as u32) * &b;
            phi.view_mut(((i - 1) * q, j * m), (q, m)).copy_from(&blk);
        }
    }
    (a, b, f, phi)
}

fn closed_form(
    f: &DMatrix<f64>,
    phi: &DMatrix<f64>,
    x: &DVector<f64>,
    rs: &DVector<f64>,
    rw: f64,
) -> DVector<f64> {
    let n = phi.ncols();
    let h = phi.transpose() * phi + DMatrix::identity(n, n) * rw;
    h.lu().solve(&(phi.transpose() * (rs - f * x))).unwrap()
}

fn cost(
    f: &DMatrix<f64>,
    phi: &DMatrix<f64>,
    x: &DVector<f64>,
    rs: &DVector<f64>,
    rw: f64,
    du: &DVector<f64>,
) -> f64 {
    let r = rs - f * x - phi * du;
    r.norm_squared() + rw * du.norm_squared()
}

fn input(xm: &[f64], r: &[f64]) -> MpcInput {
    MpcInput::from_slices(xm, r).unwrap()
}

/// State where Wang's augmented x = [Δxm; y] = [0.1, 0.2, 0.3].
const XM_PREV: [f64; 2] = [0.2, 0.3];
const XM: [f64; 2] = [0.3, 0.5];

#[test]
fn zoh_of_a_double_integrator_is_wangs_plant() {
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let (ad, bd) = discretize_zoh(&a, &b, 1.0).unwrap();
    let w = wang_model();
    assert!((ad - &w.a).abs().max() < 1e-12);
    assert!((bd - &w.b).abs().max() < 1e-12);
    let (ad, bd) = discretize_zoh(&a, &b, 0.1).unwrap();
    assert_abs_diff_eq!(ad[(0, 1)], 0.1, epsilon = 1e-12);
    assert_abs_diff_eq!(bd[(0, 0)], 0.005, epsilon = 1e-12);
    assert!(discretize_zoh(&a, &b, 0.0).is_none());
}

#[test]
fn golden_unconstrained_equals_closed_form() {
    let model = wang_model();
    let mpc = Mpc::new(wang_config(), &model, None).unwrap();
    let (_, _, f, phi) = wang_f_phi(&model, 20, 4);
    let (mf, mphi, mgamma) = mpc.prediction_matrices();
    assert!((mf - &f).abs().max() < 1e-12);
    assert!((mphi - &phi).abs().max() < 1e-12);
    assert_eq!(mgamma.abs().max(), 0.0);

    let mut s = mpc.new_state();
    assert!(mpc.initialize(&mut s, &XM_PREV, &[0.0]));
    let out = mpc.step(&mut s, &input(&XM, &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::Unconstrained);
    for (a, b) in s.augmented_state().iter().zip([0.1, 0.2, 0.3]) {
        assert_abs_diff_eq!(*a, b, epsilon = 1e-15);
    }

    let x = DVector::from_row_slice(&[0.1, 0.2, 0.3]);
    let rs = DVector::from_element(20, 1.0);
    let du = closed_form(&f, &phi, &x, &rs, 0.2);
    for (a, b) in s.delta_u_sequence().iter().zip(du.iter()) {
        assert_abs_diff_eq!(*a, *b, epsilon = 1e-10);
    }
    assert_abs_diff_eq!(out.du[0], du[0], epsilon = 1e-10);
    assert_abs_diff_eq!(out.u[0], du[0], epsilon = 1e-10);
    assert_abs_diff_eq!(out.cost, cost(&f, &phi, &x, &rs, 0.2, &du), epsilon = 1e-9);
}

#[test]
fn golden_through_clarabel_with_inactive_bounds_equals_closed_form() {
    let model = wang_model();
    let cfg = MpcConfig {
        u_min: vec![-1e3],
        u_max: vec![1e3],
        solver: MpcSolverConfig {
            skip_solver_when_feasible: false,
            ..MpcSolverConfig::default()
        },
        ..wang_config()
    };
    let mpc = Mpc::new(cfg, &model, None).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &XM_PREV, &[0.0]);
    let out = mpc.step(&mut s, &input(&XM, &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::Solver);
    assert!(out.iterations > 0);
    let (_, _, f, phi) = wang_f_phi(&model, 20, 4);
    let du = closed_form(
        &f,
        &phi,
        &DVector::from_row_slice(&[0.1, 0.2, 0.3]),
        &DVector::from_element(20, 1.0),
        0.2,
    );
    for (a, b) in s.delta_u_sequence().iter().zip(du.iter()) {
        assert_abs_diff_eq!(*a, *b, epsilon = 1e-6);
    }
}

/// Box-constrained minimisation of the cost over the input levels U (u(k+j)), by projected
/// gradient: an independent oracle for the input-bound QP.
fn projected_gradient_levels(
    f: &DMatrix<f64>,
    phi: &DMatrix<f64>,
    x: &DVector<f64>,
    rs: &DVector<f64>,
    rw: f64,
    (lo, hi): (f64, f64),
) -> DVector<f64> {
    let u_prev = 0.0;
    let nc = phi.ncols();
    // ΔU = T·U + t
    let mut t_mat = DMatrix::<f64>::identity(nc, nc);
    for j in 1..nc {
        t_mat[(j, j - 1)] = -1.0;
    }
    let mut t_vec = DVector::<f64>::zeros(nc);
    t_vec[0] = -u_prev;
    let h = phi.transpose() * phi + DMatrix::identity(nc, nc) * rw;
    let hu = t_mat.transpose() * &h * &t_mat * 2.0;
    let lmax = hu.clone().symmetric_eigen().eigenvalues.max();
    let e = rs - f * x;
    let mut u = DVector::from_element(nc, u_prev.clamp(lo, hi));
    for _ in 0..20_000 {
        let du = &t_mat * &u + &t_vec;
        let g_du = (&h * &du - phi.transpose() * &e) * 2.0;
        let g = t_mat.transpose() * g_du;
        u -= g / lmax;
        u.apply(|v| *v = v.clamp(lo, hi));
    }
    &t_mat * &u + &t_vec
}

#[test]
fn tight_input_bounds_are_respected_and_match_an_independent_solution() {
    let model = wang_model();
    let (_, _, f, phi) = wang_f_phi(&model, 20, 4);
    let x = DVector::from_row_slice(&[0.1, 0.2, 0.3]);
    let rs = DVector::from_element(20, 1.0);
    let du_free = closed_form(&f, &phi, &x, &rs, 0.2);
    let (lo, hi) = (-0.1, 0.1);
    // The unconstrained optimum violates the bounds (so the test bites).
    let levels_free: Vec<f64> = du_free
        .iter()
        .scan(0.0, |acc, d| {
            *acc += d;
            Some(*acc)
        })
        .collect();
    assert!(
        levels_free.iter().any(|u| *u > hi || *u < lo),
        "{levels_free:?}"
    );

    let cfg = MpcConfig {
        u_min: vec![lo],
        u_max: vec![hi],
        ..wang_config()
    };
    let mpc = Mpc::new(cfg, &model, None).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &XM_PREV, &[0.0]);
    let out = mpc.step(&mut s, &input(&XM, &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::Solver);
    let du = DVector::from_row_slice(s.delta_u_sequence());
    let mut level = 0.0;
    for d in du.iter() {
        level += d;
        assert!(level <= hi + 1e-7 && level >= lo - 1e-7, "level {level}");
    }
    let c_con = cost(&f, &phi, &x, &rs, 0.2, &du);
    let c_free = cost(&f, &phi, &x, &rs, 0.2, &du_free);
    assert!(c_con >= c_free - 1e-12, "{c_con} < {c_free}");
    assert_abs_diff_eq!(out.cost, c_con, epsilon = 1e-9);
    let oracle = projected_gradient_levels(&f, &phi, &x, &rs, 0.2, (lo, hi));
    for (a, b) in du.iter().zip(oracle.iter()) {
        assert_abs_diff_eq!(*a, *b, epsilon = 1e-5);
    }
    let c_oracle = cost(&f, &phi, &x, &rs, 0.2, &oracle);
    assert_abs_diff_eq!(c_con, c_oracle, epsilon = 1e-8 * c_oracle);
}

#[test]
fn input_rate_bounds_are_respected() {
    let model = wang_model();
    let cfg = MpcConfig {
        du_min: vec![-0.05],
        du_max: vec![0.05],
        ..wang_config()
    };
    let mpc = Mpc::new(cfg, &model, None).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &XM_PREV, &[0.0]);
    let out = mpc.step(&mut s, &input(&XM, &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::Solver);
    assert!(s.delta_u_sequence().iter().all(|d| d.abs() <= 0.05 + 1e-7));
    assert!(s.delta_u_sequence().iter().any(|d| d.abs() > 0.049));
}

#[test]
fn output_constraint_bounds_the_predicted_output() {
    let model = wang_model();
    let (_, _, f, phi) = wang_f_phi(&model, 20, 4);
    let x = DVector::from_row_slice(&[0.0, 0.0, 0.0]);
    let rs = DVector::from_element(20, 1.0);
    let free = closed_form(&f, &phi, &x, &rs, 0.2);
    let peak_free = (&f * &x + &phi * &free).max();
    let z_max = 0.8 * peak_free;
    let position = LinearOutput {
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        d: None,
    };
    let cfg = MpcConfig {
        z_max: vec![z_max],
        ..wang_config()
    };
    let mpc = Mpc::new(cfg, &model, Some(&position)).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &[0.0, 0.0], &[0.0]);
    let out = mpc.step(&mut s, &input(&[0.0, 0.0], &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::Solver);
    let du = DVector::from_row_slice(s.delta_u_sequence());
    let z = &f * &x + &phi * &du;
    assert!(z.max() <= z_max + 1e-6, "{} > {z_max}", z.max());
    assert!(z.max() >= z_max - 1e-3, "constraint should be active");
    assert!(cost(&f, &phi, &x, &rs, 0.2, &du) >= cost(&f, &phi, &x, &rs, 0.2, &free));
}

#[test]
fn infeasible_hard_output_constraint_falls_back_soft_one_uses_slack() {
    let model = wang_model();
    let position = LinearOutput {
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        d: None,
    };
    // Already above the bound and moving up: no input sequence within |u| ≤ 0.1 keeps the
    // position under 1.0 over the horizon.
    let xm_prev = [1.0, 0.5];
    let xm = [1.5, 0.5];
    let hard = MpcConfig {
        u_min: vec![-0.1],
        u_max: vec![0.1],
        z_max: vec![1.0],
        ..wang_config()
    };
    let mpc = Mpc::new(hard.clone(), &model, Some(&position)).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &xm_prev, &[0.0]);
    let out = mpc.step(&mut s, &input(&xm, &[0.0]), 1.0);
    assert_eq!(out.path, MpcPath::Fallback);
    assert!(out.u[0].abs() <= 0.1 + 1e-12);

    let soft = MpcConfig {
        soft_constraint_weight: Some(100.0),
        ..hard
    };
    let mpc = Mpc::new(soft, &model, Some(&position)).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &xm_prev, &[0.0]);
    let out = mpc.step(&mut s, &input(&xm, &[0.0]), 1.0);
    assert_eq!(out.path, MpcPath::Solver);
    assert!(out.slack > 0.0);
    // The most it can do is brake as hard as allowed.
    assert_abs_diff_eq!(out.u[0], -0.1, epsilon = 1e-6);
}

/// Simulates the plant under the controller and returns the outputs and inputs.
fn closed_loop(
    mpc: &Mpc,
    model: &LtiModel,
    r: &[f64],
    steps: usize,
) -> (Vec<DVector<f64>>, Vec<Vec<f64>>, usize) {
    let mut s = mpc.new_state();
    let nx = model.a.nrows();
    let mut xm = DVector::<f64>::zeros(nx);
    let mut ys = Vec::new();
    let mut us = Vec::new();
    let mut solver_ticks = 0;
    for _ in 0..steps {
        let out = mpc.step(&mut s, &input(xm.as_slice(), r), 1.0);
        assert_ne!(out.path, MpcPath::Fallback);
        if out.path == MpcPath::Solver {
            solver_ticks += 1;
        }
        let u = DVector::from_row_slice(&out.u);
        xm = &model.a * &xm + &model.b * &u;
        ys.push(&model.c * &xm);
        us.push(out.u.to_vec());
    }
    (ys, us, solver_ticks)
}

#[test]
fn closed_loop_reaches_the_setpoint() {
    let model = wang_model();
    let mpc = Mpc::new(wang_config(), &model, None).unwrap();
    let (ys, us, _) = closed_loop(&mpc, &model, &[1.0], 60);
    assert_abs_diff_eq!(ys.last().unwrap()[0], 1.0, epsilon = 1e-3);
    assert!(us.last().unwrap()[0].abs() < 1e-3);

    let bounded = MpcConfig {
        u_min: vec![-0.2],
        u_max: vec![0.2],
        ..wang_config()
    };
    let mpc = Mpc::new(bounded, &model, None).unwrap();
    let (ys, us, solver_ticks) = closed_loop(&mpc, &model, &[1.0], 80);
    assert_abs_diff_eq!(ys.last().unwrap()[0], 1.0, epsilon = 1e-3);
    assert!(us.iter().all(|u| u[0].abs() <= 0.2 + 1e-9));
    assert!(solver_ticks > 0, "the bounds never became active");
}

fn two_input_model() -> LtiModel {
    let mut a = DMatrix::zeros(4, 4);
    a.view_mut((0, 0), (2, 2)).copy_from(&wang_model().a);
    a.view_mut((2, 2), (2, 2)).copy_from(&wang_model().a);
    LtiModel {
        a,
        b: DMatrix::from_row_slice(4, 2, &[0.5, 0.1, 1.0, 0.2, 0.05, 0.5, 0.1, 1.0]),
        c: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        d: None,
    }
}

#[test]
fn multi_input_closed_form_solver_and_closed_loop() {
    let model = two_input_model();
    let (_, _, f, phi) = wang_f_phi(&model, 20, 4);
    let forced = MpcConfig {
        u_min: vec![-1e3, -1e3],
        u_max: vec![1e3, 1e3],
        solver: MpcSolverConfig {
            skip_solver_when_feasible: false,
            ..MpcSolverConfig::default()
        },
        ..wang_config()
    };
    let mpc = Mpc::new(forced, &model, None).unwrap();
    let mut s = mpc.new_state();
    let xm_prev = [0.1, -0.2, 0.3, 0.05];
    let xm = [0.2, 0.1, 0.25, 0.0];
    mpc.initialize(&mut s, &xm_prev, &[0.0, 0.0]);
    let out = mpc.step(&mut s, &input(&xm, &[1.0, -0.5]), 1.0);
    assert_eq!(out.path, MpcPath::Solver);
    let x = DVector::from_row_slice(&[0.1, 0.3, -0.05, -0.05, 0.2, 0.25]);
    let rs = DVector::from_fn(40, |i, _| if i % 2 == 0 { 1.0 } else { -0.5 });
    let du = closed_form(&f, &phi, &x, &rs, 0.2);
    for (a, b) in s.delta_u_sequence().iter().zip(du.iter()) {
        assert_abs_diff_eq!(*a, *b, epsilon = 1e-6);
    }

    let mpc = Mpc::new(wang_config(), &model, None).unwrap();
    let (ys, _, _) = closed_loop(&mpc, &model, &[1.0, -0.5], 100);
    let y = ys.last().unwrap();
    assert_abs_diff_eq!(y[0], 1.0, epsilon = 1e-3);
    assert_abs_diff_eq!(y[1], -0.5, epsilon = 1e-3);
}

#[test]
fn quarter_car_predictions_with_feedthrough_and_scaling_match_simulation() {
    let qc = QuarterCar::load();
    let model = qc.model();
    let cfg: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    let (us, ys) = (cfg.input_scale[0], cfg.output_scale[0]);
    let mpc = Mpc::new(cfg.clone(), &model, Some(&QuarterCar::travel())).unwrap();
    let (f, phi, gamma) = mpc.prediction_matrices();
    let (np, nc) = (cfg.np, cfg.nc);

    let xm_prev = DVector::from_row_slice(&[0.01, -0.2, 0.002, 0.3]);
    let u_prev = 400.0;
    let xm = &model.a * &xm_prev + &model.b * u_prev;
    let dm = model.d.as_ref().unwrap()[(0, 0)];
    // Scaled augmented state [Δxm; y_s; z_s] with y = Cm·xm (feedthrough handled by Γ).
    let mut x = DVector::zeros(6);
    x.rows_mut(0, 4).copy_from(&(&xm - &xm_prev));
    x[4] = (&model.c * &xm)[0] / ys;
    x[5] = xm[0] / cfg.constraint_scale[0];
    let du_s = DVector::from_row_slice(&[0.3, -0.7, 0.2, 0.05, -0.1]);
    let pred = f * &x + phi * &du_s + gamma * (u_prev / us);

    let mut xs = xm.clone();
    let mut u = u_prev;
    for i in 1..=np {
        if i - 1 < nc {
            u += du_s[i - 1] * us;
        }
        xs = &model.a * &xs + &model.b * u;
        // u(k+i) includes the move made at k+i (if within the control horizon).
        let u_at = if i < nc { u + du_s[i] * us } else { u };
        let y = (&model.c * &xs)[0] + dm * u_at;
        assert_abs_diff_eq!(pred[i - 1], y / ys, epsilon = 1e-9 * (1.0 + (y / ys).abs()));
    }
}

#[test]
fn quarter_car_travel_constraint_active_is_solved_and_respected() {
    let qc = QuarterCar::load();
    let model = qc.model();
    let cfg: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    let mpc = Mpc::new(cfg.clone(), &model, Some(&QuarterCar::travel())).unwrap();
    assert_eq!(mpc.constraint_rows(), 2 * cfg.nc + 2 * cfg.np);
    let mut s = mpc.new_state();
    // Travel 7.5 cm and opening at 1 m/s: it reaches the 8 cm bound within the 20 ms
    // horizon unless the actuator pulls.
    let xm_prev = DVector::from_row_slice(&[0.074, 0.5, 0.0, -0.5]);
    let xm = &model.a * &xm_prev;
    mpc.initialize(&mut s, xm_prev.as_slice(), &[0.0]);
    let out = mpc.step(&mut s, &input(xm.as_slice(), &[0.0]), qc.sample_time_s);
    assert_eq!(out.path, MpcPath::Solver, "{out:?}");
    assert!(out.u[0] < 0.0 && out.u[0] >= -3000.0 - 1e-6);
    // Simulate the planned moves; travel stays within bound + slack.
    let mut xs = xm.clone();
    let mut u = 0.0;
    let mut peak: f64 = 0.0;
    for i in 0..cfg.np {
        if i < cfg.nc {
            u += s.delta_u_sequence()[i] * cfg.input_scale[0];
        }
        assert!(u.abs() <= 3000.0 + 1e-6);
        xs = &model.a * &xs + &model.b * u;
        peak = peak.max(xs[0]);
    }
    assert!(
        peak <= 0.08 + out.slack * cfg.constraint_scale[0] + 1e-7,
        "peak {peak}, slack {}",
        out.slack
    );
    // Without the actuator the travel would exceed the bound.
    let mut free = xm.clone();
    let mut free_peak: f64 = 0.0;
    for _ in 0..cfg.np {
        free = &model.a * &free;
        free_peak = free_peak.max(free[0]);
    }
    assert!(free_peak > 0.08);
}

#[test]
fn invalid_input_holds_the_previous_command() {
    let model = wang_model();
    let mpc = Mpc::new(wang_config(), &model, None).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &[0.0, 0.0], &[0.25]);
    let out = mpc.step(&mut s, &input(&[0.0], &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::InvalidInput);
    assert_eq!(out.u[0], 0.25);
    let out = mpc.step(&mut s, &input(&[f64::NAN, 0.0], &[1.0]), 1.0);
    assert_eq!(out.path, MpcPath::InvalidInput);
}

#[test]
fn validation_names_the_parameter() {
    let model = wang_model();
    let cases: Vec<(MpcConfig, MpcConfigError, &str)> = vec![
        (
            MpcConfig {
                np: 0,
                ..wang_config()
            },
            MpcConfigError::Np,
            "mpc.np",
        ),
        (
            MpcConfig {
                nc: 21,
                ..wang_config()
            },
            MpcConfigError::Nc,
            "mpc.nc",
        ),
        (
            MpcConfig {
                ru: 0.0,
                ..wang_config()
            },
            MpcConfigError::Ru,
            "mpc.ru",
        ),
        (
            MpcConfig {
                qy: -1.0,
                ..wang_config()
            },
            MpcConfigError::Qy,
            "mpc.qy",
        ),
        (
            MpcConfig {
                input_scale: vec![1.0, 2.0],
                ..wang_config()
            },
            MpcConfigError::InputScale,
            "mpc.input_scale",
        ),
        (
            MpcConfig {
                u_min: vec![1.0],
                u_max: vec![0.0],
                ..wang_config()
            },
            MpcConfigError::UMax,
            "mpc.u_max",
        ),
        (
            MpcConfig {
                du_min: vec![0.1],
                ..wang_config()
            },
            MpcConfigError::DuMin,
            "mpc.du_min",
        ),
        (
            MpcConfig {
                z_max: vec![1.0],
                ..wang_config()
            },
            MpcConfigError::ConstraintMissing,
            "mpc.z_min",
        ),
        (
            MpcConfig {
                soft_constraint_weight: Some(-1.0),
                ..wang_config()
            },
            MpcConfigError::SoftConstraintWeight,
            "mpc.soft_constraint_weight",
        ),
    ];
    for (cfg, err, key) in cases {
        assert_eq!(Mpc::new(cfg, &model, None).unwrap_err(), err);
        assert!(err.to_string().starts_with(key), "{err}");
    }
    let mut bad = wang_model();
    bad.b = DMatrix::zeros(3, 1);
    assert_eq!(
        Mpc::new(wang_config(), &bad, None).unwrap_err(),
        MpcConfigError::ModelB
    );
    let err = toml::from_str::<MpcConfig>("np = 10\nhorizon = 3\n").unwrap_err();
    assert!(err.to_string().contains("horizon"), "{err}");
    // Defaults are seed 002's.
    let d: MpcConfig = toml::from_str("").unwrap();
    assert_eq!((d.np, d.nc, d.ru, d.qy), (10, 5, 0.02, 1.0));
}

#[test]
fn fast_solver_settings_give_the_same_move_sequence() {
    // The quarter-car configuration trades solver accuracy settings for time; compare its
    // solution with the most accurate settings.
    let qc = QuarterCar::load();
    let model = qc.model();
    let prev = DVector::from_row_slice(&[0.075, 0.5, 0.0, -0.5]);
    let xm = &model.a * &prev;
    let fast: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    assert!(!fast.solver.iterative_refinement && !fast.solver.equilibrate);
    let accurate = MpcConfig {
        solver: MpcSolverConfig {
            tolerance: 1e-10,
            iterative_refinement: true,
            equilibrate: true,
            ..fast.solver
        },
        ..fast.clone()
    };
    let mut seqs = Vec::new();
    for cfg in [fast, accurate] {
        let mpc = Mpc::new(cfg, &model, Some(&QuarterCar::travel())).unwrap();
        let mut s = mpc.new_state();
        mpc.initialize(&mut s, prev.as_slice(), &[0.0]);
        let out = mpc.step(&mut s, &input(xm.as_slice(), &[0.0]), qc.sample_time_s);
        assert_eq!(out.path, MpcPath::Solver);
        seqs.push(s.delta_u_sequence().to_vec());
    }
    // Scaled units (kN): the applied move within a millinewton, the planned later moves
    // within 50 mN (the command message quantises forces to 2 N).
    assert_abs_diff_eq!(seqs[0][0], seqs[1][0], epsilon = 1e-6);
    for (a, b) in seqs[0].iter().zip(&seqs[1]) {
        assert_abs_diff_eq!(*a, *b, epsilon = 5e-5);
    }
}

#[test]
fn reset_makes_the_next_tick_bumpless_and_states_are_send() {
    fn send<T: Send>() {}
    send::<controllers::mpc::MpcState>();
    send::<Mpc>();
    let model = wang_model();
    let mpc = Mpc::new(wang_config(), &model, None).unwrap();
    let mut s = mpc.new_state();
    mpc.step(&mut s, &input(&[0.3, 0.5], &[1.0]), 1.0);
    mpc.reset(&mut s);
    mpc.step(&mut s, &input(&[2.0, 0.0], &[1.0]), 1.0);
    // After a reset the first tick assumes no state increment: x = [0, 0, y].
    assert_eq!(s.augmented_state(), &[0.0, 0.0, 2.0]);
}
