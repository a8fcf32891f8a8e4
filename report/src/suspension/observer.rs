//! What a suspension law gets from the bus: the plant quantities the `controllers` laws take
//! (an estimated [`Outputs`]) rebuilt from the sensor frames alone — BODY_IMU (heave
//! acceleration, pitch and roll rates), RIDE_HEIGHT (suspension deflection per corner) and
//! HUB_ACCEL (wheel acceleration per corner) — plus the forces the law itself commanded.
//!
//! - Heave velocity and displacement: the heave acceleration through a second-order washout,
//!   `p̈ = a − 2ζω·ṗ − ω²·p` (ζ = 1/√2), i.e. a double integrator whose drift from an
//!   accelerometer bias or a body that settles at a new height is bounded and fades at `ω`.
//!   Pitch and roll angles: the rates through a leaky integrator `θ̇ = q − ω·θ`.
//! - Body velocity at a corner from the rigid body: `żs_i = v + p_i·θ̇ + r_i·φ̇`,
//!   `p = [−a, −a, b, b]` (pitch positive nose down), `r = [w, −w, w, −w]` (roll positive
//!   left side up), as in the plant's full car.
//! - Deflection rate: backward difference of the ride height through a first-order low-pass
//!   (exact discretisation, `α = 1 − e^(−ω·dt)`); wheel velocity `żu = żs − ḋ`. Optionally
//!   (`deflection_rate_from_body_balance`, linear quarter car only) from Newton on the sprung
//!   mass instead, `ms·z̈s = −k·d − c·ḋ + u` (seed 002's body equation), so
//!   `ḋ = (u − k·d − ms·z̈s)/c` with the measured heave acceleration, this tick's ride height and
//!   the force commanded last tick: no differentiator lag, and a resolution of `ms/c` times
//!   BODY_IMU's 0.005 m/s² instead of the ride height's 0.1 mm per tick.
//! - Dynamic tire load from the wheel's force balance (Newton on the unsprung mass):
//!   `mu·z̈u = Fs(d) + Fd(ḋ) − u + ΔFt`, so `ΔFt = mu·z̈u − Fs(d) − Fd(ḋ) + u` with the
//!   corner's own spring and damper laws and `u` the force commanded last tick; tire
//!   deflection `zu − zr ≈ −ΔFt/kt` (the tire damping's share is neglected).
//!
//! The tire load is evaluated when a HUB_ACCEL frame arrives (5 ms cycle) and held until the
//! next. Every estimate holds its last value between frames and restarts from zero while a message
//! has not arrived yet. The estimated `Outputs` carries the dynamic tire load in
//! `tire_force_n` with `static_tire_force_n = 0` (only their difference is used).

use chassis_can::messages::AnyMessage;
use controllers::bsmc::suspension_force;
use plant::models::Outputs;
use plant::params::{NonlinearCornerParams, QuarterCarParams, VehicleParams};
use plant::scenario::SensorFrames;
use serde::Deserialize;

/// Index of BODY_IMU, RIDE_HEIGHT and HUB_ACCEL in [`SensorFrames`].
const IMU: usize = 0;
const RIDE: usize = 1;
const HUB: usize = 3;

/// Observer settings (optional `[observer]` table of an adapter file; defaults below).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverConfig {
    /// Corner frequency ω/2π of the heave washout, Hz.
    pub heave_washout_hz: f64,
    /// Leak ω/2π of the pitch and roll angle integrators, Hz.
    pub angle_leak_hz: f64,
    /// Low-pass corner of the deflection-rate differentiator, Hz.
    pub deflection_rate_filter_hz: f64,
    /// Linear quarter car: take the deflection rate from the body's force balance (see the
    /// module documentation) instead of the differentiator. Ignored on other vehicles.
    pub deflection_rate_from_body_balance: bool,
}

impl Default for ObserverConfig {
    /// 0.05 Hz washouts keep the body modes (≥ 1 Hz) within 3° of phase of a true integral;
    /// the 40 Hz differentiator lags the 10–15 Hz wheel hop by under 20° while smoothing the
    /// 0.1 mm ride-height quantisation (0.05 m/s per loop tick raw).
    fn default() -> Self {
        Self {
            heave_washout_hz: 0.05,
            angle_leak_hz: 0.05,
            deflection_rate_filter_hz: 40.0,
            deflection_rate_from_body_balance: false,
        }
    }
}

/// A corner's spring and damper, as the law knows them from the vehicle file.
#[derive(Debug, Clone, Copy, PartialEq)]
enum CornerLaw {
    Linear { k: f64, c: f64 },
    Nonlinear(NonlinearCornerParams),
}

impl CornerLaw {
    fn force(&self, d: f64, dd: f64) -> f64 {
        match self {
            Self::Linear { k, c } => k * d + c * dd,
            Self::Nonlinear(p) => suspension_force(p, d, dd),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Corner {
    law: CornerLaw,
    unsprung_kg: f64,
    tire_n_per_m: f64,
}

fn linear(c: &QuarterCarParams) -> Corner {
    Corner {
        law: CornerLaw::Linear {
            k: c.spring_n_per_m,
            c: c.damper_ns_per_m,
        },
        unsprung_kg: c.unsprung_mass_kg,
        tire_n_per_m: c.tire_stiffness_n_per_m,
    }
}

fn nonlinear(c: &NonlinearCornerParams) -> Corner {
    Corner {
        law: CornerLaw::Nonlinear(*c),
        unsprung_kg: c.unsprung_mass_kg,
        tire_n_per_m: c.tire_stiffness_n_per_m,
    }
}

/// The observer: vehicle geometry, corner laws, and the filter states.
#[derive(Debug, Clone, Copy)]
pub struct Observer {
    cfg: ObserverConfig,
    corners: [Corner; 4],
    /// Half car: the commanded axle force is the sum of its two corner commands.
    axle_sums: bool,
    /// Linear quarter car with the body-balance deflection rate: `(ms, k, c)`.
    body_balance: Option<(f64, f64, f64)>,
    pa: [f64; 4],
    ra: [f64; 4],
    heave: f64,
    heave_rate: f64,
    pitch: f64,
    roll: f64,
    imu_seen: bool,
    last_d: [f64; 4],
    d_rate: [f64; 4],
    ride_seen: bool,
    /// The tire load was computed from a new HUB_ACCEL frame this tick.
    tire_fresh: bool,
    out: Outputs,
}

impl Observer {
    /// For a vehicle; `None` for a vehicle without an actuated suspension model.
    #[must_use]
    pub fn new(vehicle: &VehicleParams, cfg: ObserverConfig) -> Option<Self> {
        let (corners, pa, ra, axle_sums) = match vehicle {
            VehicleParams::QuarterLinear(p) => ([linear(&p.car); 4], [0.0; 4], [0.0; 4], false),
            VehicleParams::QuarterHydraulic(p) => ([linear(&p.car); 4], [0.0; 4], [0.0; 4], false),
            VehicleParams::QuarterNonlinear(p) => {
                ([nonlinear(&p.corner); 4], [0.0; 4], [0.0; 4], false)
            }
            VehicleParams::HalfNonlinear(p) => {
                let (a, b) = (p.body.cg_to_front_m, p.body.cg_to_rear_m);
                let f = nonlinear(&p.front);
                let r = nonlinear(&p.rear);
                ([f, f, r, r], [-a, -a, b, b], [0.0; 4], true)
            }
            VehicleParams::FullNonlinear(p) => {
                let (a, b, w) = (p.body.cg_to_front_m, p.body.cg_to_rear_m, p.body.roll_arm_m);
                let f = nonlinear(&p.front);
                let r = nonlinear(&p.rear);
                ([f, f, r, r], [-a, -a, b, b], [w, -w, w, -w], false)
            }
            VehicleParams::FullAirBraking(_) => return None,
        };
        let body_balance = match vehicle {
            VehicleParams::QuarterLinear(p)
                if cfg.deflection_rate_from_body_balance && p.car.damper_ns_per_m > 0.0 =>
            {
                Some((
                    p.car.sprung_mass_kg,
                    p.car.spring_n_per_m,
                    p.car.damper_ns_per_m,
                ))
            }
            _ => None,
        };
        Some(Self {
            cfg,
            corners,
            axle_sums,
            body_balance,
            pa,
            ra,
            heave: 0.0,
            heave_rate: 0.0,
            pitch: 0.0,
            roll: 0.0,
            imu_seen: false,
            last_d: [0.0; 4],
            d_rate: [0.0; 4],
            ride_seen: false,
            tire_fresh: false,
            out: Outputs {
                corner_used: [true; 4],
                ..Outputs::default()
            },
        })
    }

    /// Advances by `dt` with this tick's frames; `applied_n` are the forces commanded on the
    /// previous tick (FL, FR, RL, RR). Returns the estimate.
    pub fn update(&mut self, frames: &SensorFrames, applied_n: &[f64; 4], dt: f64) -> &Outputs {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
        let tau = std::f64::consts::TAU;
        if let Some(AnyMessage::BodyImu(m)) = frames.latest[IMU] {
            if self.imu_seen {
                let w = tau * self.cfg.heave_washout_hz;
                // Semi-implicit Euler of the washout: velocity first, then position.
                let acc = m.heave_accel
                    - std::f64::consts::SQRT_2 * w * self.heave_rate
                    - w * w * self.heave;
                self.heave_rate += acc * dt;
                self.heave += self.heave_rate * dt;
                let k = (-tau * self.cfg.angle_leak_hz * dt).exp();
                let leak = tau * self.cfg.angle_leak_hz;
                self.pitch = self.pitch * k + m.pitch_rate * (1.0 - k) / leak;
                self.roll = self.roll * k + m.roll_rate * (1.0 - k) / leak;
            }
            self.imu_seen = true;
            let o = &mut self.out;
            o.heave_accel_mps2 = m.heave_accel;
            o.heave_m = self.heave;
            o.heave_rate_mps = self.heave_rate;
            o.pitch_rad = self.pitch;
            o.pitch_rate_radps = m.pitch_rate;
            o.roll_rad = self.roll;
            o.roll_rate_radps = m.roll_rate;
        }
        if let Some(AnyMessage::RideHeight(m)) = frames.latest[RIDE] {
            let d = [
                m.ride_height_fl,
                m.ride_height_fr,
                m.ride_height_rl,
                m.ride_height_rr,
            ];
            if self.ride_seen && dt > 0.0 {
                let alpha = 1.0 - (-tau * self.cfg.deflection_rate_filter_hz * dt).exp();
                for ((rate, now), last) in self.d_rate.iter_mut().zip(d).zip(self.last_d) {
                    let raw = (now - last) / dt;
                    *rate += alpha * (raw - *rate);
                }
            }
            self.last_d = d;
            self.ride_seen = true;
            self.out.deflection_m = d;
            self.out.deflection_rate_mps = self.d_rate;
        }
        if let (Some((ms, k, c)), true) = (self.body_balance, self.imu_seen && self.ride_seen) {
            // Newton on the sprung mass: ms·z̈s = −k·d − c·ḋ + u.
            let o = &mut self.out;
            o.deflection_rate_mps[0] =
                (applied_n[0] - k * o.deflection_m[0] - ms * o.heave_accel_mps2) / c;
        }
        let o = &mut self.out;
        for i in 0..4 {
            o.body_corner_velocity_mps[i] =
                o.heave_rate_mps + self.pa[i] * o.pitch_rate_radps + self.ra[i] * o.roll_rate_radps;
        }
        // The tire load is computed when a HUB_ACCEL frame arrives (every 5 ms), from that
        // frame and this tick's deflection, rate and force, and held until the next one: a
        // held wheel acceleration mixed with fresh spring forces would be a different instant.
        self.tire_fresh = false;
        if let (true, Some(AnyMessage::HubAccel(m))) = (frames.fresh[HUB], frames.latest[HUB]) {
            self.tire_fresh = true;
            let hub = [
                m.hub_accel_fl,
                m.hub_accel_fr,
                m.hub_accel_rl,
                m.hub_accel_rr,
            ];
            o.hub_accel_mps2 = hub;
            for (i, c) in self.corners.iter().enumerate() {
                let u = if self.axle_sums {
                    let j = if i < 2 { 0 } else { 2 };
                    applied_n[j] + applied_n[j + 1]
                } else {
                    applied_n[i]
                };
                let load = c.unsprung_kg * hub[i]
                    - c.law.force(o.deflection_m[i], o.deflection_rate_mps[i])
                    + u;
                o.tire_force_n[i] = load;
                o.static_tire_force_n[i] = 0.0;
                o.tire_deflection_m[i] = -load / c.tire_n_per_m;
            }
        }
        o.actuator_force_n = *applied_n;
        &self.out
    }

    /// Estimated body displacement above corner `i` (heave plus pitch and roll arms), m.
    #[must_use]
    pub fn corner_heave_m(&self, i: usize) -> f64 {
        self.out.heave_m + self.pa[i] * self.out.pitch_rad + self.ra[i] * self.out.roll_rad
    }

    /// True for the half car, whose plant sums the two corner commands of an axle.
    #[must_use]
    pub fn sums_axles(&self) -> bool {
        self.axle_sums
    }

    /// True when the latest update computed the tire load from a new HUB_ACCEL frame (it is
    /// held between frames).
    #[must_use]
    pub fn tire_load_fresh(&self) -> bool {
        self.tire_fresh
    }

    /// The latest estimate.
    #[must_use]
    pub fn outputs(&self) -> &Outputs {
        &self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant::scenario::{Runner, Scenario};

    /// RMS error of the observer's deflection rate against the plant's true one over seed
    /// 002's sine road, the actuator commanding a force that varies (so `u` matters).
    fn deflection_rate_rms_error(cfg: ObserverConfig) -> f64 {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let s = Scenario::load(root.join("configs/scenarios/seed002_sine.toml")).unwrap();
        let mut obs = Observer::new(&s.vehicle, cfg).unwrap();
        let mut runner = Runner::new(&s, false).unwrap();
        let mut frames = SensorFrames::default();
        let dt = runner.dt();
        let mut applied = [0.0; 4];
        let (mut sum, mut n) = (0.0, 0_u32);
        while !runner.done() {
            runner.sense(&mut frames);
            let est = obs.update(&frames, &applied, dt).deflection_rate_mps[0];
            let t = runner.time();
            applied[0] = 300.0 * (7.0 * t).sin();
            runner.apply(&plant::scenario::Commands {
                force_n: applied,
                ..plant::scenario::Commands::default()
            });
            let col = plant::scenario::LOG_COLUMNS.len()
                + plant::scenario::LOG_CORNER_COLUMNS
                    .iter()
                    .position(|c| *c == "deflection_rate_mps")
                    .unwrap();
            let truth = runner.log().rows.last().unwrap()[col];
            if t > 0.5 {
                sum += (est - truth).powi(2);
                n += 1;
            }
            runner.advance();
        }
        (sum / f64::from(n)).sqrt()
    }

    #[test]
    fn body_balance_tracks_the_deflection_rate_closer_than_the_differentiator() {
        let diff = deflection_rate_rms_error(ObserverConfig::default());
        let balance = deflection_rate_rms_error(ObserverConfig {
            deflection_rate_from_body_balance: true,
            ..ObserverConfig::default()
        });
        println!(
            "deflection-rate RMS error: differentiator {diff:.4} m/s, body balance {balance:.4} m/s"
        );
        // The sine road drives the deflection rate to about 0.5 m/s.
        assert!(balance < 0.5 * diff, "{balance} vs {diff}");
        assert!(balance < 0.01, "{balance}");
    }
}
