//! Seed 000's NN-predictive controller: the NARX derivatives against finite differences, the
//! optimiser against the closed-form optimum of a linear model, Levenberg–Marquardt on data
//! of a known network, configuration errors, and no allocation in `step` (with the committed
//! weights).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use controllers::Controller;
use controllers::nn::{
    LmConfig, Narx, NnWeightsFile, Nnpc, NnpcConfig, NnpcConfigError, NnpcInput, OneStepModel,
    Range, Sequence, SplitMix64, train,
};
use nalgebra::{DMatrix, DVector};

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the only
// addition is a counter increment on a const-initialised thread-local `Cell`, which neither
// allocates nor unwinds.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: `ptr` was allocated by `System` (through this wrapper) with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` (through this wrapper) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.with(Cell::get);
    let r = f();
    (r, ALLOCATIONS.with(Cell::get) - before)
}

const UNIT: Range = Range {
    min: -1.0,
    max: 1.0,
};

fn random_narx(seed: u64, ny: usize, nu: usize, hidden: usize) -> Narx {
    let mut rng = SplitMix64::new(seed);
    let n = hidden * (ny + nu + 2) + 1;
    let theta: Vec<f64> = (0..n).map(|_| rng.range(-0.8, 0.8)).collect();
    Narx::from_params(ny, nu, hidden, UNIT, UNIT, &theta).unwrap()
}

fn seed_config() -> NnpcConfig {
    NnpcConfig {
        cost_horizon_start: 1,
        cost_horizon: 90,
        control_horizon: 20,
        control_weight: 0.009,
        search_parameter: 0.021,
        iterations: 10,
        backtrack_factor: 0.5,
        max_backtracks: 10,
        tolerance: 1e-4,
        u_min: -1.0,
        u_max: 1.0,
    }
}

#[test]
fn narx_jacobians_match_central_differences() {
    let net = random_narx(7, 7, 7, 9);
    let mut rng = SplitMix64::new(99);
    let phi: Vec<f64> = (0..14).map(|_| rng.range(-1.0, 1.0)).collect();
    let p = net.n_params();
    assert_eq!(p, 9 * 16 + 1);
    let mut jac = vec![0.0; p];
    let y = net.param_jacobian(&phi, &mut jac);
    assert!((y - net.forward(&phi)).abs() < 1e-15);
    let h = 1e-6;
    let theta = net.params().to_vec();
    let mut probe = net.clone();
    for k in 0..p {
        let mut t = theta.clone();
        t[k] += h;
        probe.set_params(&t);
        let up = probe.forward(&phi);
        t[k] -= 2.0 * h;
        probe.set_params(&t);
        let down = probe.forward(&phi);
        let fd = (up - down) / (2.0 * h);
        assert!(
            (jac[k] - fd).abs() < 1e-8 * (1.0 + fd.abs()),
            "param {k}: analytic {} fd {fd}",
            jac[k]
        );
    }
    let mut grad = vec![0.0; 14];
    let y2 = net.forward_input_gradient(&phi, &mut grad);
    assert_eq!(y, y2);
    for l in 0..14 {
        let mut x = phi.clone();
        x[l] += h;
        let up = net.forward(&x);
        x[l] -= 2.0 * h;
        let down = net.forward(&x);
        let fd = (up - down) / (2.0 * h);
        assert!((grad[l] - fd).abs() < 1e-8 * (1.0 + fd.abs()), "input {l}");
    }
}

#[test]
fn weights_round_trip_and_scaling() {
    let net = random_narx(3, 2, 3, 4);
    let back = Narx::new(&net.weights()).unwrap();
    assert_eq!(back, net);
    let r = Range { min: 4.0, max: 8.0 };
    assert_eq!(r.scale(4.0), -1.0);
    assert_eq!(r.scale(8.0), 1.0);
    assert!((r.unscale(r.scale(5.3)) - 5.3).abs() < 1e-14);
    let mut w = net.weights();
    w.hidden_bias.pop();
    assert!(Narx::new(&w).is_err());
}

/// `y(k+1) = a·y(k) + b·u(k) + c·u(k−1)`, identity scaling: a linear "network".
struct Arx {
    a: f64,
    b: f64,
    c: f64,
    range: Range,
}

impl OneStepModel for Arx {
    fn output_delays(&self) -> usize {
        1
    }
    fn input_delays(&self) -> usize {
        2
    }
    fn input_range(&self) -> Range {
        self.range
    }
    fn output_range(&self) -> Range {
        self.range
    }
    fn predict(&self, phi: &[f64]) -> f64 {
        self.a * phi[0] + self.b * phi[1] + self.c * phi[2]
    }
    fn predict_gradient(&self, phi: &[f64], g: &mut [f64]) -> f64 {
        g[0] = self.a;
        g[1] = self.b;
        g[2] = self.c;
        self.predict(phi)
    }
}

/// The unconstrained optimum of the quadratic cost, built independently: predictions are
/// affine in the plan, `ŷ = f + G·U`; `G`'s columns are the responses to unit moves, simulated
/// here by plain recursion, and `U* = (GᵀG + ρ·DᵀD)⁻¹·(Gᵀ(r − f) + ρ·Dᵀ·e0·u_prev)`.
fn closed_form(m: &Arx, c: &NnpcConfig, y0: f64, u_prev: f64, r: f64) -> DVector<f64> {
    let (n2, nu) = (c.cost_horizon, c.control_horizon);
    let simulate = |plan: &[f64]| -> Vec<f64> {
        let mut y = y0;
        let mut u1 = u_prev; // u(k+τ−2)
        let mut out = Vec::new();
        for tau in 1..=n2 {
            let u = plan[(tau - 1).min(nu - 1)];
            y = m.a * y + m.b * u + m.c * u1;
            u1 = u;
            out.push(y);
        }
        out
    };
    let f = simulate(&vec![0.0; nu]);
    let mut g = DMatrix::zeros(n2, nu);
    for i in 0..nu {
        let mut e = vec![0.0; nu];
        e[i] = 1.0;
        let yi = simulate(&e);
        for t in 0..n2 {
            g[(t, i)] = yi[t] - f[t];
        }
    }
    let mut d = DMatrix::zeros(nu, nu);
    for i in 0..nu {
        d[(i, i)] = 1.0;
        if i > 0 {
            d[(i, i - 1)] = -1.0;
        }
    }
    let mut e0 = DVector::zeros(nu);
    e0[0] = u_prev;
    let resid = DVector::from_iterator(n2, f.iter().map(|fi| r - fi));
    let h = g.transpose() * &g + c.control_weight * d.transpose() * &d;
    let rhs = g.transpose() * resid + c.control_weight * d.transpose() * e0;
    h.lu().solve(&rhs).unwrap()
}

#[test]
fn optimiser_reaches_the_closed_form_optimum_of_a_linear_model() {
    let m = Arx {
        a: 0.95,
        b: 0.02,
        c: 0.01,
        range: Range {
            min: -100.0,
            max: 100.0,
        },
    };
    let mut c = seed_config();
    c.u_min = -100.0;
    c.u_max = 100.0;
    let nnpc = Nnpc::new(c, Arx { ..m }).unwrap();
    let mut st = nnpc.new_state();
    // First sample: histories primed with y(k) and u = 0.
    let out = nnpc.step(
        &mut st,
        &NnpcInput {
            measurement: 0.3,
            reference: 1.0,
        },
        0.01,
    );
    let u_star = closed_form(&m, &c, 0.3, 0.0, 1.0);
    // The range maps ±100 onto ±1, so the plan is scaled by 1/100.
    for (i, p) in st.plan_scaled().iter().enumerate() {
        assert!(
            (p * 100.0 - u_star[i]).abs() < 1e-6 * (1.0 + u_star[i].abs()),
            "move {i}: {} vs {}",
            p * 100.0,
            u_star[i]
        );
    }
    assert!((out.u - u_star[0]).abs() < 1e-6 * (1.0 + u_star[0].abs()));
    // The cost is exactly quadratic: one Gauss–Newton step lands on the optimum.
    assert!(out.iterations >= 1 && out.iterations <= 2, "{out:?}");
    assert!(out.cost < out.initial_cost);
    // The predicted track is the model's rollout of the plan.
    let track = st.predicted_track();
    assert_eq!(track.len(), 90);
    let mut y = 0.3;
    let mut u1 = 0.0;
    for (tau, tr) in track.iter().enumerate() {
        let u = st.plan_scaled()[tau.min(19)] * 100.0;
        y = m.a * y + m.b * u + m.c * u1;
        u1 = u;
        assert!((tr - y).abs() < 1e-9);
    }
}

#[test]
fn a_bound_holds_the_command_at_the_limit() {
    // Nu = 1: J is a convex quadratic in one variable, so the bounded optimum is the
    // unconstrained one clipped.
    let m = Arx {
        a: 0.9,
        b: 0.05,
        c: 0.0,
        range: UNIT,
    };
    let mut c = seed_config();
    c.control_horizon = 1;
    c.cost_horizon = 30;
    let free = closed_form(&m, &c, 0.0, 0.0, 0.8)[0];
    assert!(free > 0.3, "test premise: {free}");
    c.u_max = 0.3;
    let nnpc = Nnpc::new(c, Arx { ..m }).unwrap();
    let mut st = nnpc.new_state();
    let out = nnpc.step(
        &mut st,
        &NnpcInput {
            measurement: 0.0,
            reference: 0.8,
        },
        0.01,
    );
    assert!((out.u - 0.3).abs() < 1e-12, "{out:?}");
    // Below the bound the optimum is interior and matches the closed form.
    c.u_max = 1.0;
    let free_small = closed_form(&m, &c, 0.0, 0.0, 0.1)[0];
    let nnpc = Nnpc::new(c, Arx { ..m }).unwrap();
    let mut st = nnpc.new_state();
    let out = nnpc.step(
        &mut st,
        &NnpcInput {
            measurement: 0.0,
            reference: 0.1,
        },
        0.01,
    );
    assert!(free_small < 1.0);
    assert!(
        (out.u - free_small).abs() < 1e-9,
        "{} vs {free_small}",
        out.u
    );
}

#[test]
fn receding_horizon_regulates_a_nonlinear_network_to_the_reference() {
    // A stable network with a known monotone input effect: y(k+1) = tanh(0.8·y + 0.5·u)-like.
    let w = controllers::nn::NarxWeights {
        output_delays: 1,
        input_delays: 1,
        input_range: UNIT,
        output_range: UNIT,
        hidden_weights: vec![vec![0.8, 0.5]],
        hidden_bias: vec![0.0],
        output_weights: vec![1.0],
        output_bias: 0.0,
    };
    let net = Narx::new(&w).unwrap();
    let mut c = seed_config();
    c.cost_horizon = 20;
    c.control_horizon = 5;
    let nnpc = Nnpc::new(c, net.clone()).unwrap();
    let mut st = nnpc.new_state();
    let mut y = 0.0;
    let r = 0.4;
    for _ in 0..40 {
        let out = nnpc.step(
            &mut st,
            &NnpcInput {
                measurement: y,
                reference: r,
            },
            0.01,
        );
        assert!((-1.0..=1.0).contains(&out.u));
        y = net.forward(&[y, out.u]);
    }
    // At steady state tanh(0.8·r + 0.5·u) = r  →  u = (atanh r − 0.8 r)/0.5.
    let u_ss = (r.atanh() - 0.8 * r) / 0.5;
    let out = nnpc.step(
        &mut st,
        &NnpcInput {
            measurement: y,
            reference: r,
        },
        0.01,
    );
    assert!((y - r).abs() < 1e-3, "y {y}");
    assert!((out.u - u_ss).abs() < 1e-2, "u {} vs {u_ss}", out.u);
}

#[test]
fn configuration_errors_name_the_parameter() {
    let m = || random_narx(1, 2, 2, 3);
    let ok = seed_config();
    assert!(Nnpc::new(ok, m()).is_ok());
    type Edit = fn(&mut NnpcConfig);
    let cases: [(Edit, NnpcConfigError); 10] = [
        (|c| c.cost_horizon = 0, NnpcConfigError::CostHorizon),
        (
            |c| c.cost_horizon_start = 91,
            NnpcConfigError::CostHorizonStart,
        ),
        (|c| c.control_horizon = 91, NnpcConfigError::ControlHorizon),
        (|c| c.control_weight = -1.0, NnpcConfigError::ControlWeight),
        (
            |c| c.search_parameter = 0.0,
            NnpcConfigError::SearchParameter,
        ),
        (|c| c.iterations = 0, NnpcConfigError::Iterations),
        (
            |c| c.backtrack_factor = 1.0,
            NnpcConfigError::BacktrackFactor,
        ),
        (|c| c.max_backtracks = 0, NnpcConfigError::MaxBacktracks),
        (|c| c.u_min = 2.0, NnpcConfigError::InputBounds),
        (|c| c.tolerance = 1.0, NnpcConfigError::Tolerance),
    ];
    for (f, e) in cases {
        let mut c = ok;
        f(&mut c);
        assert_eq!(Nnpc::new(c, m()).unwrap_err(), e);
        assert!(e.to_string().starts_with("nnpc."));
    }
}

#[test]
fn levenberg_marquardt_recovers_a_known_network() {
    // Data from a teacher network driven by random steps; a student of the same shape from
    // another initialisation must predict held-out data far better than persistence.
    let teacher = {
        let w = controllers::nn::NarxWeights {
            output_delays: 2,
            input_delays: 2,
            input_range: UNIT,
            output_range: UNIT,
            hidden_weights: vec![vec![1.2, -0.4, 0.6, 0.2], vec![-0.3, 0.2, 0.9, -0.5]],
            hidden_bias: vec![0.1, -0.2],
            output_weights: vec![0.7, 0.4],
            output_bias: 0.05,
        };
        Narx::new(&w).unwrap()
    };
    let mut rng = SplitMix64::new(5);
    let mut seqs = Vec::new();
    for _ in 0..3 {
        let mut s = Sequence::default();
        let (mut y1, mut y2, mut u1) = (0.0, 0.0, 0.0);
        let mut u = 0.0;
        for k in 0..400 {
            if k % 7 == 0 {
                u = rng.range(-1.0, 1.0);
            }
            let y = teacher.forward(&[y1, y2, u, u1]);
            s.u.push(u);
            s.y.push(y1);
            y2 = y1;
            y1 = y;
            u1 = u;
        }
        seqs.push(s);
    }
    let cfg = LmConfig {
        hidden: 2,
        output_delays: 2,
        input_delays: 2,
        max_epochs: 300,
        restarts: 3,
        seed: 11,
        ..LmConfig::default()
    };
    let r = train(&seqs, &cfg).unwrap();
    println!(
        "teacher: training {:.2e} validation {:.2e} persistence {:.2e} epochs {} {:?}",
        r.training_nmse, r.validation_nmse, r.persistence_validation_nmse, r.epochs, r.stop
    );
    assert!(r.validation_nmse < 1e-6, "{}", r.validation_nmse);
    assert!(r.validation_nmse < 1e-3 * r.persistence_validation_nmse);
    // The multi-step stage (own outputs fed back over 5 samples) keeps the fit: its gradient
    // runs through the recursion, so an error there would stall LM well above this.
    let multi = LmConfig {
        prediction_steps: 5,
        ..cfg
    };
    let r5 = train(&seqs, &multi).unwrap();
    println!(
        "5-step: training {:.2e} validation {:.2e} persistence {:.2e} epochs {} {:?}",
        r5.training_nmse, r5.validation_nmse, r5.persistence_validation_nmse, r5.epochs, r5.stop
    );
    assert!(r5.validation_nmse < 1e-6, "{}", r5.validation_nmse);
    assert!(r5.validation_nmse < 1e-3 * r5.persistence_validation_nmse);
    // Bad settings are named.
    let bad = LmConfig {
        validation_fraction: 0.0,
        ..cfg
    };
    assert_eq!(
        train(&seqs, &bad).unwrap_err(),
        controllers::nn::LmError::ValidationFraction
    );
}

#[test]
fn step_with_the_committed_weights_does_not_allocate() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/nn/seed000_air_narx.json"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let file: NnWeightsFile = serde_json::from_str(&text).unwrap();
    let net = Narx::new(&file.corners[0].network).unwrap();
    assert_eq!(
        (net.hidden(), net.output_delays(), net.input_delays()),
        (9, 7, 7)
    );
    let nnpc = Nnpc::new(seed_config(), net).unwrap();
    let mut st = nnpc.new_state();
    let mut y = 0.0;
    let (iters, n) = allocations(|| {
        let mut iters = 0;
        for k in 0..30 {
            y = 0.01 * (f64::from(k) * 0.3).sin();
            let out = nnpc.step(
                &mut st,
                &NnpcInput {
                    measurement: y,
                    reference: 0.002,
                },
                0.01,
            );
            iters += out.iterations;
        }
        iters
    });
    assert!(iters > 0);
    assert_eq!(n, 0, "NNPC step allocated {n} times");
}
