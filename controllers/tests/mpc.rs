//! MPC: Wang's tutorial plant as the golden case, constraints against an independent
//! projected-gradient solution, closed loops, and the quarter car's predictions checked by
//! simulating the plant.

mod common;

use approx::assert_abs_diff_eq;
use common::QuarterCar;
use controllers::Controller;
use controllers::mpc::{
    LinearOutput, LtiModel, Mpc, MpcConfig, MpcConfigError, MpcInput, MpcPath, MpcSolverConfig,
    StateIncrement, discretize_zoh,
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

/// `StateIncrement::Model`: the same moves as Wang's measured increment while the plant
/// follows the model, and after a state jump (a position step with no velocity, as a road step
/// moves a tire's deflection) predictions that are the plant's own from the jumped state —
/// where the measured increment predicts the jump repeating every tick.
#[test]
fn model_increment_is_wangs_undisturbed_and_takes_a_jump_as_a_new_level() {
    let model = wang_model();
    let (np, nc) = (wang_config().np, wang_config().nc);
    let measured = Mpc::new(wang_config(), &model, None).unwrap();
    let by_model = Mpc::new(
        MpcConfig {
            increment: StateIncrement::Model,
            ..wang_config()
        },
        &model,
        None,
    )
    .unwrap();
    let (_, ua, _) = closed_loop(&measured, &model, &[1.0], 40);
    let (_, ub, _) = closed_loop(&by_model, &model, &[1.0], 40);
    for (a, b) in ua.iter().zip(&ub) {
        assert_abs_diff_eq!(a[0], b[0], epsilon = 1e-9);
    }
    let r = [1.0];
    for (mpc, exact) in [(&measured, false), (&by_model, true)] {
        let mut s = mpc.new_state();
        let mut xm = DVector::<f64>::zeros(2);
        let mut u = DVector::<f64>::zeros(1);
        for k in 0..12 {
            if k == 10 {
                xm[0] += 0.5;
            }
            let out = mpc.step(&mut s, &input(xm.as_slice(), &r), 1.0);
            if k == 10 {
                let (f, phi, _) = mpc.prediction_matrices();
                let x = DVector::from_row_slice(s.augmented_state());
                let du = DVector::from_row_slice(s.delta_u_sequence());
                let y_pred = f * &x + phi * &du;
                // The plant simulated from the jumped state under the planned moves.
                let (mut xs, mut us) = (xm.clone(), u.clone());
                let mut worst = 0.0_f64;
                for i in 0..np {
                    if i < nc {
                        us[0] += du[i];
                    }
                    xs = &model.a * &xs + &model.b * &us;
                    worst = worst.max(((&model.c * &xs)[0] - y_pred[i]).abs());
                }
                if exact {
                    assert!(worst < 1e-9, "model increment: prediction error {worst}");
                } else {
                    assert!(worst > 0.1, "measured increment: prediction error {worst}");
                }
            }
            u = DVector::from_row_slice(&out.u);
            xm = &model.a * &xm + &model.b * &u;
        }
    }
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

/// An independent reference for the full-car MPC (`mpc_full_car.toml` on seed 001's car):
/// the QP of the module documentation built by simulating the discrete plant — predictions
/// are linear in `ΔU`, so one simulation per move gives `Φ` and `H` column by column — and
/// solved by `clarabel` with every row and its most accurate settings. Returns the scaled
/// `ΔU` and the slack.
fn full_car_reference(
    model: &LtiModel,
    travel: &LinearOutput,
    cfg: &MpcConfig,
    xm: &DVector<f64>,
    u_prev: &[f64],
) -> (DVector<f64>, f64) {
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    let (np, nc) = (cfg.np, cfg.nc);
    let (nu, ny, nz) = (model.b.ncols(), model.c.nrows(), travel.c.nrows());
    let nv = nc * nu;
    let d = model.d.clone().unwrap();
    // Scaled predictions y(k+i), z(k+i) (i = 1..=Np) and inputs u(k+j) (j < Nc) for a move
    // sequence, by simulation: u(k+i) = u(k−1) + Σ_{j ≤ min(i, Nc−1)} Δu(k+j).
    let predict = |du: &[f64]| -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let u_at = |i: usize| -> DVector<f64> {
            DVector::from_fn(nu, |m, _| {
                u_prev[m]
                    + (0..=i.min(nc - 1)).map(|j| du[j * nu + m]).sum::<f64>() * cfg.input_scale[m]
            })
        };
        let mut x = xm.clone();
        let (mut y, mut z, mut u) = (Vec::new(), Vec::new(), Vec::new());
        for j in 0..nc {
            u.extend(u_at(j).iter().zip(&cfg.input_scale).map(|(v, s)| v / s));
        }
        for i in 1..=np {
            x = &model.a * &x + &model.b * u_at(i - 1);
            let yi = &model.c * &x + &d * u_at(i);
            y.extend(yi.iter().zip(&cfg.output_scale).map(|(v, s)| v / s));
            let zi = &travel.c * &x;
            z.extend(zi.iter().zip(&cfg.constraint_scale).map(|(v, s)| v / s));
        }
        (y, z, u)
    };
    let (y0, z0, u0) = predict(&vec![0.0; nv]);
    let col = |base: &[f64], pert: &[f64]| -> Vec<f64> {
        pert.iter().zip(base).map(|(p, b)| p - b).collect()
    };
    let mut phi_y = DMatrix::zeros(np * ny, nv);
    let mut phi_z = DMatrix::zeros(np * nz, nv);
    let mut phi_u = DMatrix::zeros(nc * nu, nv);
    for j in 0..nv {
        let mut e = vec![0.0; nv];
        e[j] = 1.0;
        let (y, z, u) = predict(&e);
        phi_y.set_column(j, &DVector::from_vec(col(&y0, &y)));
        phi_z.set_column(j, &DVector::from_vec(col(&z0, &z)));
        phi_u.set_column(j, &DVector::from_vec(col(&u0, &u)));
    }
    // ½·J + ρε + ½ρε², J = qy·|Y|² + ru·|ΔU|² (setpoint 0).
    let rho = cfg.soft_constraint_weight.unwrap();
    let n = nv + 1;
    let mut p = DMatrix::zeros(n, n);
    p.view_mut((0, 0), (nv, nv))
        .copy_from(&(phi_y.transpose() * &phi_y * cfg.qy + DMatrix::identity(nv, nv) * cfg.ru));
    p[(nv, nv)] = rho;
    let mut q = vec![0.0; n];
    q[..nv].copy_from_slice((phi_y.transpose() * DVector::from_vec(y0) * cfg.qy).as_slice());
    q[nv] = rho;
    // Rows: ±u ≤ bound, ±z − ε ≤ bound, −ε ≤ 0.
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
    for (r, &u0r) in u0.iter().enumerate() {
        let m = r % nu;
        let mut a: Vec<f64> = phi_u.row(r).iter().copied().collect();
        a.push(0.0);
        rows.push((a.clone(), cfg.u_max[m] / cfg.input_scale[m] - u0r));
        rows.push((
            a.iter().map(|v| -v).collect(),
            -cfg.u_min[m] / cfg.input_scale[m] + u0r,
        ));
    }
    for (r, &z0r) in z0.iter().enumerate() {
        let s = r % nz;
        let mut a: Vec<f64> = phi_z.row(r).iter().copied().collect();
        a.push(-1.0);
        rows.push((a.clone(), cfg.z_max[s] / cfg.constraint_scale[s] - z0r));
        let mut neg: Vec<f64> = a[..nv].iter().map(|v| -v).collect();
        neg.push(-1.0);
        rows.push((neg, -cfg.z_min[s] / cfg.constraint_scale[s] + z0r));
    }
    let mut eps_row = vec![0.0; n];
    eps_row[nv] = -1.0;
    rows.push((eps_row, 0.0));
    let a = DMatrix::from_fn(rows.len(), n, |i, j| rows[i].0[j]);
    let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let p_csc = csc(&p.upper_triangle());
    let a_csc = csc(&a);
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 200,
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(
        &p_csc,
        &q,
        &a_csc,
        &b,
        &[NonnegativeConeT(b.len())],
        settings,
    )
    .unwrap();
    solver.solve();
    assert!(
        matches!(solver.solution.status, SolverStatus::Solved),
        "reference: {:?}",
        solver.solution.status
    );
    let x = &solver.solution.x;
    (DVector::from_column_slice(&x[..nv]), x[nv].max(0.0))
}

/// A dense matrix as CSC (zeros dropped).
fn csc(m: &DMatrix<f64>) -> clarabel::algebra::CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    clarabel::algebra::CscMatrix::new(m.nrows(), m.ncols(), colptr, rowval, nzval)
}

/// A small deterministic generator of test states (xorshift64*), in [−1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        2.0 * (v as f64 / (1u64 << 53) as f64) - 1.0
    }
}

/// Plans the moves of `seq` (scaled) from `xm` and checks every constraint of
/// `mpc_full_car.toml` along the horizon: forces within ±5 kN, travels within ±0.14 m widened
/// by the slack.
fn assert_full_car_plan_feasible(
    model: &LtiModel,
    travel: &LinearOutput,
    cfg: &MpcConfig,
    xm: &DVector<f64>,
    u_prev: &[f64],
    seq: &[f64],
    slack: f64,
) {
    let nu = 4;
    let mut u = DVector::from_column_slice(u_prev);
    let mut x = xm.clone();
    for i in 0..cfg.np {
        if i < cfg.nc {
            for m in 0..nu {
                u[m] += seq[i * nu + m] * cfg.input_scale[m];
                assert!(
                    u[m] <= cfg.u_max[m] + 1e-6 && u[m] >= cfg.u_min[m] - 1e-6,
                    "u {u}"
                );
            }
        }
        x = &model.a * &x + &model.b * &u;
        let z = &travel.c * &x;
        for (s, zs) in z.iter().enumerate() {
            let widen = slack * cfg.constraint_scale[s] + 1e-9;
            assert!(
                *zs <= cfg.z_max[s] + widen && *zs >= cfg.z_min[s] - widen,
                "travel {s} at step {i}: {zs}"
            );
        }
    }
}

#[test]
fn full_car_screened_step_equals_the_full_qp_and_holds_every_constraint() {
    let cfg: MpcConfig = common::load_config("mpc_full_car.toml");
    assert!(cfg.solver.screening && cfg.solver.polish);
    // With the polish: exact (the polish certifies the full QP's optimum).
    let largest = screened_steps_against_the_full_qp(&cfg, 1e-6);
    println!("screening and polish: largest relative error of the first move {largest:.1e}");
    // Screening alone: clarabel on a subset of the rows, accurate to its tolerance (tightened
    // here: at the file's 1e-7 the first move is off by up to 1.3e-3 relative).
    let mut alone = cfg.clone();
    alone.solver.polish = false;
    alone.solver.tolerance = 1e-10;
    alone.solver.max_iter = 100;
    let largest = screened_steps_against_the_full_qp(&alone, 1e-5);
    println!("screening alone: largest relative error of the first move {largest:.1e}");
}

#[test]
fn a_certified_guess_answers_the_tick_when_clarabel_fails() {
    // Clarabel allowed one iteration cannot solve the benchmark's tick. With the polish, the
    // guess it certified before the solve is the full QP's optimum and answers the tick;
    // without it the tick falls back to the clipped unconstrained move.
    let (model, travel) =
        controllers::mpc::full_car_model(&common::seed001_full(), common::LOOP_PERIOD_S, &[])
            .unwrap();
    let mut cfg: MpcConfig = common::load_config("mpc_full_car.toml");
    cfg.solver.max_iter = 1;
    let xp = common::full_car_hard_state();
    let up = [0.0; 4];
    let xm_prev = DVector::from_column_slice(&xp);
    let xm = &model.a * &xm_prev;
    let (reference, ref_slack) = full_car_reference(&model, &travel, &cfg, &xm, &up);
    let du_ref: Vec<f64> = (0..4).map(|m| reference[m] * cfg.input_scale[m]).collect();
    let scale = du_ref.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
    let mut alone = cfg.clone();
    alone.solver.polish = false;
    for (polish, cfg) in [(true, cfg), (false, alone)] {
        let mpc = Mpc::new(cfg, &model, Some(&travel)).unwrap();
        let mut s = mpc.new_state();
        mpc.initialize(&mut s, xm_prev.as_slice(), &up);
        let out = mpc.step(
            &mut s,
            &input(xm.as_slice(), &[0.0; 3]),
            common::LOOP_PERIOD_S,
        );
        assert!(out.solves >= 1, "{out:?}");
        if polish {
            // Reported as such, so a solver failing every tick does not look healthy.
            assert!(out.path == MpcPath::Certified && out.polished, "{out:?}");
            assert!(
                (out.slack - ref_slack).abs() <= 1e-6 * (1.0 + ref_slack),
                "{out:?}"
            );
            for m in 0..4 {
                assert!(
                    (out.du[m] - du_ref[m]).abs() <= 1e-6 * scale,
                    "Δu {:?} vs the full QP's {du_ref:?}",
                    out.du
                );
            }
        } else {
            assert_eq!(out.path, MpcPath::Fallback, "{out:?}");
        }
    }
}

/// The benchmark's tick and random states near the bounds, each solved by the MPC `cfg`
/// (screening on) cold and again warm, against the full QP solved independently: the first
/// moves within `tol` (relative), every constraint of the plan held. Returns the largest
/// relative error.
fn screened_steps_against_the_full_qp(cfg: &MpcConfig, tol: f64) -> f64 {
    let (model, travel) =
        controllers::mpc::full_car_model(&common::seed001_full(), common::LOOP_PERIOD_S, &[])
            .unwrap();
    let polish = cfg.solver.polish;
    let mpc = Mpc::new(cfg.clone(), &model, Some(&travel)).unwrap();
    let rows = mpc.constraint_rows();
    assert_eq!(rows, 2 * 4 * cfg.nc + 2 * 4 * cfg.np);

    // The benchmark's tick (front-left wheel 0.13 m below the body, closing fast), then
    // random states with travels near their bounds, fast wheels and forces already applied.
    let mut cases: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    let hard = common::full_car_hard_state().to_vec();
    cases.push((hard, vec![0.0; 4]));
    let mut rng = Rng(0x5eed_0002);
    for _ in 0..10 {
        let mut xp = vec![0.0; 14];
        xp[plant::models::full::ZG] = 0.03 * rng.next();
        xp[plant::models::full::PITCH] = 0.02 * rng.next();
        xp[plant::models::full::ROLL] = 0.02 * rng.next();
        xp[plant::models::full::VZG] = 0.4 * rng.next();
        for c in 0..4 {
            xp[plant::models::full::ZU[c]] = 0.13 * rng.next();
            xp[plant::models::full::VZU[c]] = 0.9 * rng.next();
        }
        let up: Vec<f64> = (0..4).map(|_| 4000.0 * rng.next()).collect();
        cases.push((xp, up));
    }

    let (mut screened, mut discriminating) = (0, 0);
    let mut worst = 0.0_f64;
    for (xp, up) in &cases {
        // A state the plant reaches from xm_prev under u_prev (the predictions' premise).
        let xm_prev = DVector::from_column_slice(xp);
        let xm = &model.a * &xm_prev + &model.b * DVector::from_column_slice(up);
        let (reference, ref_slack) = full_car_reference(&model, &travel, cfg, &xm, up);
        let du_ref: Vec<f64> = (0..4).map(|m| reference[m] * cfg.input_scale[m]).collect();
        let scale = du_ref.iter().fold(1.0_f64, |a, v| a.max(v.abs()));

        let mut s = mpc.new_state();
        // Cold (no remembered active set), then the same tick again with the active set the
        // first left behind.
        for pass in ["cold", "warm"] {
            mpc.initialize(&mut s, xm_prev.as_slice(), up);
            let out = mpc.step(
                &mut s,
                &input(xm.as_slice(), &[0.0; 3]),
                common::LOOP_PERIOD_S,
            );
            let err = (0..4).fold(0.0_f64, |a, m| a.max((out.du[m] - du_ref[m]).abs())) / scale;
            worst = worst.max(err);
            println!(
                "{pass}: {:?}, {} solves, {} rows of {rows}, relative error {err:.1e}",
                out.path, out.solves, out.qp_rows
            );
            for m in 0..4 {
                assert!(
                    (out.du[m] - du_ref[m]).abs() <= tol * scale,
                    "{pass} {xp:?}: Δu {:?} vs the full QP's {du_ref:?} ({out:?})",
                    out.du
                );
            }
            if out.path == MpcPath::Solver {
                assert_eq!(out.polished, polish, "{out:?}");
                // Clarabel solves every constrained tick, on a screened subset of the rows.
                assert!(out.qp_rows < rows && out.solves >= 1, "{out:?}");
                assert!((out.slack - ref_slack).abs() <= tol.max(1e-6) * (1.0 + ref_slack));
            } else {
                assert_eq!(out.path, MpcPath::UnconstrainedFeasible);
            }
            assert_full_car_plan_feasible(
                &model,
                &travel,
                cfg,
                &xm,
                up,
                s.delta_u_sequence(),
                out.slack,
            );
            if pass == "cold" && out.path == MpcPath::Solver {
                screened += 1;
            }
        }
        // The comparison discriminates: the clipped unconstrained optimum is far from it.
        let unconstrained = Mpc::new(
            MpcConfig {
                u_min: Vec::new(),
                u_max: Vec::new(),
                z_min: Vec::new(),
                z_max: Vec::new(),
                constraint_scale: Vec::new(),
                soft_constraint_weight: None,
                ..cfg.clone()
            },
            &model,
            None,
        )
        .unwrap();
        let mut su = unconstrained.new_state();
        unconstrained.initialize(&mut su, xm_prev.as_slice(), up);
        let free = unconstrained.step(&mut su, &input(xm.as_slice(), &[0.0; 3]), 0.002);
        assert_eq!(free.path, MpcPath::Unconstrained);
        let far = (0..4).any(|m| {
            let clipped = (up[m] + free.du[m]).clamp(cfg.u_min[m], cfg.u_max[m]) - up[m];
            (clipped - du_ref[m]).abs() > 1e-3 * scale
        });
        if far {
            discriminating += 1;
        }
    }
    // Most of the states need the QP, and on them a merely clipped move would fail the check.
    assert!(
        screened >= 6,
        "only {screened} of {} ticks solved a QP",
        cases.len()
    );
    assert!(discriminating >= screened, "{discriminating} of {screened}");
    worst
}

/// Seed 001's full car (its linearisation, sampled at the MPC period `dt`) under the MPC `cfg`
/// for `ticks` ticks on a `height`, 60 ms left-side bump, front then rear wheel 0.12 s later; the
/// road enters through the model's road-height and road-rate columns, which the MPC does not
/// see. Each tick the screened, polished MPC (running, so it carries its active set from tick
/// to tick) is compared with the same tick solved as the full QP: by clarabel alone at its
/// most accurate settings (the screened objective must not be higher), and polished (the
/// same moves within 1e-6 relative). Returns the ticks that solved a QP, those with one
/// clarabel solve, and the largest difference (N) from clarabel alone.
fn full_car_bump_against_the_full_qp(
    cfg: &MpcConfig,
    extra: &[controllers::mpc::ExtraOutput],
    dt: f64,
    ticks: usize,
    height: f64,
) -> (usize, usize, f64) {
    use plant::models::full::{U_ROAD, U_ROAD_RATE};
    let params = common::seed001_full();
    let (model, travel) = controllers::mpc::full_car_model(&params, dt, extra).unwrap();
    let car = plant::models::full::FullCar::new(&params).unwrap();
    let ss = car.state_space();
    let a = DMatrix::from_fn(14, 14, |i, j| ss.a[(i, j)]);
    let b_all = DMatrix::from_fn(14, 12, |i, j| ss.b[(i, j)]);
    let (ad, bd) = discretize_zoh(&a, &b_all, dt).unwrap();

    let mpc = Mpc::new(cfg.clone(), &model, Some(&travel)).unwrap();
    let setpoint = vec![0.0; mpc.output_dim()];
    let full = Mpc::new(
        MpcConfig {
            solver: MpcSolverConfig {
                tolerance: 1e-10,
                iterative_refinement: true,
                equilibrate: true,
                screening: false,
                polish: false,
                max_iter: 200,
                ..cfg.solver
            },
            ..cfg.clone()
        },
        &model,
        Some(&travel),
    )
    .unwrap();
    let full_polished = Mpc::new(
        MpcConfig {
            solver: MpcSolverConfig {
                screening: false,
                ..cfg.solver
            },
            ..cfg.clone()
        },
        &model,
        Some(&travel),
    )
    .unwrap();
    let mut s = mpc.new_state();
    let mut sf = full.new_state();
    let mut sp = full_polished.new_state();
    let rho = cfg.soft_constraint_weight.unwrap();
    // The QP objective ×2: J + 2ρε + ρε².
    let objective =
        |o: &controllers::mpc::MpcOutput| o.cost + 2.0 * rho * o.slack + rho * o.slack.powi(2);

    let bump = |t: f64| -> (f64, f64) {
        let (h, len) = (height, 0.06);
        if (0.0..len).contains(&t) {
            let w = std::f64::consts::PI / len;
            (0.5 * h * (1.0 - (w * t).cos()), 0.5 * h * w * (w * t).sin())
        } else {
            (0.0, 0.0)
        }
    };
    let mut x = DVector::zeros(14);
    let mut x_prev = x.clone();
    let mut u = [0.0; 4];
    let (mut solved, mut one_solve, mut polished) = (0, 0, 0);
    let (mut worst, mut worst_ipm) = (0.0_f64, 0.0_f64);
    for k in 0..ticks {
        let t = k as f64 * dt;
        let out = mpc.step(&mut s, &input(x.as_slice(), &setpoint), dt);
        // The full QP on the same tick, from the same previous state and input.
        full.initialize(&mut sf, x_prev.as_slice(), &u);
        let ipm = full.step(&mut sf, &input(x.as_slice(), &setpoint), dt);
        assert_eq!(ipm.path, out.path);
        assert!(
            objective(&out) <= objective(&ipm) + 1e-9 * (1.0 + objective(&ipm)),
            "tick {k}: {out:?} vs {ipm:?}"
        );
        full_polished.initialize(&mut sp, x_prev.as_slice(), &u);
        let reference = full_polished.step(&mut sp, &input(x.as_slice(), &setpoint), dt);
        let scale = reference.du.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
        let err = (0..4).fold(0.0_f64, |a, m| a.max((out.du[m] - reference.du[m]).abs())) / scale;
        assert!(err <= 1e-6, "tick {k}: {out:?} vs {reference:?}");
        worst = worst.max(err);
        worst_ipm = worst_ipm
            .max((0..4).fold(0.0_f64, |a, m| a.max((out.du[m] - ipm.du[m]).abs())) / 5000.0);
        if out.path == MpcPath::Solver {
            solved += 1;
            assert!(out.solves >= 1, "tick {k}: {out:?}");
            one_solve += usize::from(out.solves == 1);
            polished += usize::from(out.polished);
        }
        u.copy_from_slice(&out.u);
        // Plant: forces, then the road under the left wheels (front, rear 0.12 s later).
        let mut w = DVector::zeros(12);
        for m in 0..4 {
            w[m] = u[m];
        }
        let (zf, vf) = bump(t - 0.02);
        let (zr, vr) = bump(t - 0.14);
        for (c, (z, v)) in [(0, (zf, vf)), (2, (zr, vr))] {
            w[U_ROAD[c]] = z;
            w[U_ROAD_RATE[c]] = v;
        }
        x_prev.copy_from(&x);
        x = &ad * &x + &bd * &w;
    }
    println!(
        "{solved} of {ticks} ticks solved a QP, {one_solve} with one clarabel solve, \
         {polished} polished; first move against the polished full QP: largest relative \
         difference {worst:.1e}; against clarabel alone: {:.1} N",
        worst_ipm * 5000.0
    );
    assert_eq!(polished, solved);
    (solved, one_solve, worst_ipm * 5000.0)
}

#[test]
fn full_car_screening_over_a_bump_in_closed_loop_matches_the_full_qp_every_tick() {
    let cfg: MpcConfig = common::load_config("mpc_full_car.toml");
    let (solved, one_solve, _) =
        full_car_bump_against_the_full_qp(&cfg, &[], common::LOOP_PERIOD_S, 300, 0.06);
    assert!(
        solved >= 20,
        "the bump should activate constraints: {solved}"
    );
    assert!(one_solve * 10 >= solved * 9, "{one_solve} of {solved}");
}

#[test]
fn screening_on_the_loop_configuration_matches_the_full_qp_every_tick() {
    // mpc_full_car_loop.toml (its MPC period and tracked body velocities; the two keys the
    // MPC itself does not read are the loop's) with screening and polish turned on. Its
    // gentler tuning needs a 15 cm bump to reach the travel and force bounds.
    let path = common::configs_dir().join("mpc_full_car_loop.toml");
    let mut doc: toml::Table = std::fs::read_to_string(path).unwrap().parse().unwrap();
    let dt = doc.remove("sample_time_s").unwrap().as_float().unwrap();
    let extra: Vec<controllers::mpc::ExtraOutput> =
        doc.remove("extra_outputs").unwrap().try_into().unwrap();
    let mut cfg: MpcConfig = doc.try_into().unwrap();
    cfg.solver.screening = true;
    cfg.solver.polish = true;
    let (solved, _, _) = full_car_bump_against_the_full_qp(&cfg, &extra, dt, 60, 0.15);
    assert!(
        solved >= 5,
        "the bump should activate constraints: {solved}"
    );
}

#[test]
fn screening_and_polish_give_the_quarter_cars_optimum() {
    // The quarter car's travel-active tick (as in fast_solver_settings_give_the_same_move_
    // sequence), solved with screening and polish, against the full QP at clarabel's most
    // accurate settings.
    let qc = QuarterCar::load();
    let model = qc.model();
    let prev = DVector::from_row_slice(&[0.075, 0.5, 0.0, -0.5]);
    let xm = &model.a * &prev;
    let base: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    let screened = MpcConfig {
        solver: MpcSolverConfig {
            screening: true,
            polish: true,
            ..base.solver
        },
        ..base.clone()
    };
    let accurate = MpcConfig {
        solver: MpcSolverConfig {
            tolerance: 1e-10,
            iterative_refinement: true,
            equilibrate: true,
            ..base.solver
        },
        ..base
    };
    let mut runs = Vec::new();
    for cfg in [screened, accurate] {
        let mpc = Mpc::new(cfg, &model, Some(&QuarterCar::travel())).unwrap();
        let mut s = mpc.new_state();
        mpc.initialize(&mut s, prev.as_slice(), &[0.0]);
        let out = mpc.step(&mut s, &input(xm.as_slice(), &[0.0]), qc.sample_time_s);
        assert_eq!(out.path, MpcPath::Solver);
        runs.push((out, s.delta_u_sequence().to_vec()));
    }
    let (screened, accurate) = (&runs[0], &runs[1]);
    assert!(
        screened.0.polished && screened.0.qp_rows < 2 * 5 + 2 * 10,
        "{:?}",
        screened.0
    );
    assert!(!accurate.0.polished && accurate.0.qp_rows == 2 * 5 + 2 * 10);
    // Scaled units (kN): within a millinewton.
    for (a, b) in screened.1.iter().zip(&accurate.1) {
        assert_abs_diff_eq!(*a, *b, epsilon = 1e-6);
    }
}

#[test]
fn screening_and_polish_on_wangs_plant_hard_and_soft_bounds() {
    let with = |cfg: MpcConfig| MpcConfig {
        solver: MpcSolverConfig {
            screening: true,
            polish: true,
            ..cfg.solver
        },
        ..cfg
    };
    let model = wang_model();
    let (_, _, f, phi) = wang_f_phi(&model, 20, 4);
    let rs = DVector::from_element(20, 1.0);

    // Hard input bounds (8 rows), against the projected-gradient oracle: exact to its
    // accuracy, where clarabel alone is within 1e-5.
    let x = DVector::from_row_slice(&[0.1, 0.2, 0.3]);
    let cfg = with(MpcConfig {
        u_min: vec![-0.1],
        u_max: vec![0.1],
        ..wang_config()
    });
    let mpc = Mpc::new(cfg, &model, None).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &XM_PREV, &[0.0]);
    let out = mpc.step(&mut s, &input(&XM, &[1.0]), 1.0);
    assert!(out.path == MpcPath::Solver && out.polished, "{out:?}");
    let oracle = projected_gradient_levels(&f, &phi, &x, &rs, 0.2, (-0.1, 0.1));
    for (a, b) in s.delta_u_sequence().iter().zip(oracle.iter()) {
        assert_abs_diff_eq!(*a, *b, epsilon = 1e-9);
    }

    // A hard output bound (20 rows): on the bound, not above it.
    let position = LinearOutput {
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        d: None,
    };
    let x0 = DVector::zeros(3);
    let free = closed_form(&f, &phi, &x0, &rs, 0.2);
    let z_max = 0.8 * (&f * &x0 + &phi * &free).max();
    let mpc = Mpc::new(
        with(MpcConfig {
            z_max: vec![z_max],
            ..wang_config()
        }),
        &model,
        Some(&position),
    )
    .unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &[0.0, 0.0], &[0.0]);
    let out = mpc.step(&mut s, &input(&[0.0, 0.0], &[1.0]), 1.0);
    assert!(out.path == MpcPath::Solver && out.polished, "{out:?}");
    assert!(out.qp_rows < 20, "{out:?}");
    let z = &f * &x0 + &phi * DVector::from_row_slice(s.delta_u_sequence());
    assert!(
        z.max() <= z_max + 1e-12 && z.max() >= z_max - 1e-12,
        "{} vs {z_max}",
        z.max()
    );

    // Infeasible hard bounds still fall back; soft ones use the slack and brake fully.
    let (xm_prev, xm) = ([1.0, 0.5], [1.5, 0.5]);
    let hard = with(MpcConfig {
        u_min: vec![-0.1],
        u_max: vec![0.1],
        z_max: vec![1.0],
        ..wang_config()
    });
    for (cfg, path) in [
        (hard.clone(), MpcPath::Fallback),
        (
            MpcConfig {
                soft_constraint_weight: Some(100.0),
                ..hard
            },
            MpcPath::Solver,
        ),
    ] {
        let mpc = Mpc::new(cfg, &model, Some(&position)).unwrap();
        let mut s = mpc.new_state();
        mpc.initialize(&mut s, &xm_prev, &[0.0]);
        let out = mpc.step(&mut s, &input(&xm, &[0.0]), 1.0);
        assert_eq!(out.path, path, "{out:?}");
        if path == MpcPath::Solver {
            assert!(out.slack > 0.0 && out.polished, "{out:?}");
            assert_abs_diff_eq!(out.u[0], -0.1, epsilon = 1e-12);
        }
    }
}
