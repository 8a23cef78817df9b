//! The simulated plant: arm + DC motors + contact, integrated by RK4 (spec §2, §5, §6).
//!
//! State x = (q, q̇, i) (3n). Right-hand side, with the held (saturated) voltages u:
//!
//! - (D(q) + diag(N²J_m)) q̈ = N K_T i − τ_f(q̇) − h(q, q̇) + J_nᵀλ (paper eqs. 1, 3, 6),
//!   h = B(q,q̇)q̇ + g(q) from the model (g dropped when gravity is switched off),
//! - L di/dt = u − R i − K_e N q̇ for enabled drives, di/dt = 0 and i = 0 for disabled ones
//!   (eqs. 4–5),
//! - λ from the contact law (spec §5, [`contact`]): rigid Baumgarte multiplier, compliant
//!   spring-damper, or none.
//!
//! RK4 at `plant.step_s` (100 µs) with the voltage held constant over the step (zero-order
//! hold, spec §6). Every buffer is allocated in the constructor: [`Plant::step`] does not
//! allocate. The mechanics evaluated at the end of a step (needed anyway for the force
//! sensor) are reused as the first RK4 stage of the next step, so a step costs four
//! evaluations of the model.

pub mod actuator;
pub mod contact;
mod initial_state;
pub mod integrator;
mod linalg;
pub mod params;
pub mod sensors;

pub use actuator::{DriveState, Motor, COULOMB_SMOOTHING_VELOCITY};
pub use contact::{Contact, ContactEval, ContactLaw};
pub use initial_state::{initial_state, solve_ik, IkSolution, InitialState, InitialStateOptions};
pub use params::{ContactConfig, ContactModel, ScenarioConfig, ScenarioKind, SensorConfig};
pub use sensors::{SensorModel, SensorReading};

use hfpc_dynamics::{ArmDynamics, ToolPointOut};
use integrator::{OdeSystem, Rk4};
use linalg::{cholesky_in_place, cholesky_solve_in_place};
use nalgebra::{DMatrix, DVector, Vector3};

/// Why the plant refused a call or could not continue. Refusals leave the state unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// A configuration value is unusable.
    #[error("config key `{key}`: {message}")]
    Config {
        /// Dotted key.
        key: String,
        /// Why.
        message: String,
    },
    /// The model and the motor list disagree.
    #[error("the model has {model} active joints but {motors} motors are configured")]
    MotorCount {
        /// Active joints of the model.
        model: usize,
        /// Motors configured.
        motors: usize,
    },
    /// A voltage command of the wrong length.
    #[error("voltage command has {got} entries, the plant has {expected} motors")]
    VoltageCount {
        /// Motors.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// NaN or ±inf in a voltage command: refused, never integrated.
    #[error("voltage command for joint {joint} is not finite ({value} V); command refused")]
    NonFiniteVoltage {
        /// Joint index.
        joint: usize,
        /// Offending value.
        value: f64,
    },
    /// A duration that is negative or not finite.
    #[error("duration must be finite and >= 0 s, got {0}")]
    InvalidDuration(f64),
    /// A state vector of the wrong length.
    #[error("state `{name}` has {got} entries, the plant has {expected} joints")]
    StateLength {
        /// Which vector.
        name: &'static str,
        /// Joints.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// A state value that is not finite.
    #[error("state `{name}[{joint}]` is not finite ({value})")]
    NonFiniteState {
        /// Which vector.
        name: &'static str,
        /// Joint index.
        joint: usize,
        /// Offending value.
        value: f64,
    },
    /// The joint-space inertia is not positive definite (or not finite) at some state.
    #[error("the joint-space inertia is not positive definite at t = {t_s} s")]
    SingularInertia {
        /// Plant time.
        t_s: f64,
    },
    /// J_n D⁻¹ J_nᵀ vanishes: the tool cannot move along the normal (rigid contact undefined).
    #[error("rigid contact undefined: J_n D⁻¹ J_nᵀ = {value:e} at t = {t_s} s")]
    DegenerateContact {
        /// The value.
        value: f64,
        /// Plant time.
        t_s: f64,
    },
    /// The state became non-finite; the step was not taken.
    #[error("the simulation diverged at t = {t_s} s (non-finite state); step not taken")]
    Diverged {
        /// Plant time.
        t_s: f64,
    },
    /// Inverse kinematics for the initial state failed.
    #[error("inverse kinematics did not reach the start point: residual {residual_m:e} m after {iterations} iterations")]
    IkFailed {
        /// |p(q) − p*| (m).
        residual_m: f64,
        /// Iterations used.
        iterations: usize,
    },
    /// The inverse-kinematics solution violates a joint limit.
    #[error("inverse kinematics solution q[{joint}] = {value} is outside [{lower}, {upper}]: choose another plant.ik_seed")]
    IkOutOfLimits {
        /// Joint.
        joint: usize,
        /// Value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
}

impl PlantError {
    pub(crate) fn config(key: impl Into<String>, message: impl Into<String>) -> PlantError {
        PlantError::Config {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// The plant state (q, q̇, i).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// Joint positions (rad or m).
    pub q: DVector<f64>,
    /// Joint velocities (rad/s or m/s).
    pub qd: DVector<f64>,
    /// Motor currents (A).
    pub current_a: DVector<f64>,
}

/// Event counters since construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlantCounters {
    /// Integration steps taken (full and partial).
    pub steps: u64,
    /// Joint voltage commands beyond the supply, clamped (one per joint and command).
    pub saturated_commands: u64,
    /// Steps ending with contact loss (rigid: λ < 0; compliant: no force).
    pub contact_loss_samples: u64,
    /// Voltage commands refused (NaN/inf or wrong length).
    pub refused_commands: u64,
    /// Drives disabled because |i| exceeded `current_limit_a`.
    pub current_faults: u64,
}

/// The right-hand side with its scratch (private: the plant owns it).
struct PlantSystem {
    model: Box<dyn ArmDynamics + Send>,
    motors: Vec<Motor>,
    drives: Vec<DriveState>,
    contact: Contact,
    gravity: bool,
    n: usize,
    voltage_v: DVector<f64>,
    t_s: f64,
    // scratch
    q: DVector<f64>,
    qd: DVector<f64>,
    cur: DVector<f64>,
    d: DMatrix<f64>,
    h: DVector<f64>,
    g: DVector<f64>,
    qdd: DVector<f64>,
    w: DVector<f64>,
    jn: DVector<f64>,
    jv: DMatrix<f64>,
    p: Vector3<f64>,
    jdq: Vector3<f64>,
    // mechanics at `cache_x`
    cache_valid: bool,
    cache_x: DVector<f64>,
    cache_qdd: DVector<f64>,
    cache_contact: ContactEval,
}

impl PlantSystem {
    /// q̈ (into `self.qdd`) and the contact at state `x`. `need_tool` forces the tool point
    /// to be evaluated for the contact-free model too (for φ in the sensors).
    fn mechanics(&mut self, x: &DVector<f64>, need_tool: bool) -> Result<ContactEval, PlantError> {
        let n = self.n;
        let xs = x.as_slice();
        self.q.as_mut_slice().copy_from_slice(&xs[..n]);
        self.qd.as_mut_slice().copy_from_slice(&xs[n..2 * n]);
        self.cur.as_mut_slice().copy_from_slice(&xs[2 * n..3 * n]);
        let law = self.contact.law;
        let with_tool = need_tool || !matches!(law, ContactLaw::None);
        self.model.mass_nonlinear_tool(
            &self.q,
            &self.qd,
            &mut self.d,
            &mut self.h,
            with_tool.then_some(ToolPointOut {
                p: &mut self.p,
                jv: &mut self.jv,
                jv_dot_qd: &mut self.jdq,
            }),
        );
        if !self.gravity {
            self.model.gravity(&self.q, &mut self.g);
            self.h -= &self.g;
        }
        for (j, m) in self.motors.iter().enumerate() {
            self.d[(j, j)] += m.reflected_inertia();
            // right-hand side N K_T i − τ_f − h (eqs. 1, 6)
            self.qdd[j] = m.joint_torque(self.cur[j]) - m.friction_torque(self.qd[j]) - self.h[j];
        }
        if !cholesky_in_place(&mut self.d) {
            return Err(PlantError::SingularInertia { t_s: self.t_s });
        }
        cholesky_solve_in_place(&self.d, &mut self.qdd);

        if !with_tool {
            return Ok(ContactEval::default());
        }
        let nrm = self.contact.plane.normal;
        for j in 0..n {
            self.jn[j] =
                self.jv[(0, j)] * nrm.x + self.jv[(1, j)] * nrm.y + self.jv[(2, j)] * nrm.z;
        }
        let phi = self.contact.plane.signed_distance(&self.p);
        let phid = self.jn.dot(&self.qd);
        let mut eval = ContactEval {
            force_n: 0.0,
            signed_distance_m: phi,
            distance_rate_mps: phid,
            in_contact: false,
            lost: false,
        };
        let lambda = match law {
            ContactLaw::None => return Ok(eval),
            ContactLaw::Rigid { omega_rad_s } => {
                // spec §5: λ = (−2ωφ̇ − ω²φ − nᵀJ̇q̇ − J_n q̈_free)/(J_n D⁻¹ J_nᵀ)
                self.w.copy_from(&self.jn);
                cholesky_solve_in_place(&self.d, &mut self.w);
                let m_inv = self.jn.dot(&self.w);
                if !(m_inv.is_finite() && m_inv > 1e-12) {
                    return Err(PlantError::DegenerateContact {
                        value: m_inv,
                        t_s: self.t_s,
                    });
                }
                let l = Contact::rigid_multiplier(
                    omega_rad_s,
                    phi,
                    phid,
                    nrm.dot(&self.jdq),
                    self.jn.dot(&self.qdd),
                    m_inv,
                );
                eval.lost = l < 0.0;
                l
            }
            ContactLaw::Compliant {
                stiffness_n_per_m,
                damping_n_s_per_m,
            } => {
                let (l, raw) =
                    Contact::compliant_force(stiffness_n_per_m, damping_n_s_per_m, phi, phid);
                eval.lost = raw <= 0.0;
                if l > 0.0 {
                    self.w.copy_from(&self.jn);
                    cholesky_solve_in_place(&self.d, &mut self.w);
                }
                l
            }
        };
        if lambda != 0.0 {
            // q̈ = q̈_free + D⁻¹J_nᵀλ
            self.qdd.axpy(lambda, &self.w, 1.0);
        }
        eval.force_n = lambda;
        eval.in_contact = lambda > 0.0;
        Ok(eval)
    }

    /// Mechanics at `x`, kept as the cache for the next RK4 first stage.
    fn evaluate(&mut self, x: &DVector<f64>) -> Result<ContactEval, PlantError> {
        let eval = self.mechanics(x, true)?;
        self.cache_x.copy_from(x);
        self.cache_qdd.copy_from(&self.qdd);
        self.cache_contact = eval;
        self.cache_valid = true;
        Ok(eval)
    }
}

impl OdeSystem for PlantSystem {
    type Error = PlantError;

    fn derivative(&mut self, x: &DVector<f64>, dx: &mut DVector<f64>) -> Result<(), PlantError> {
        let n = self.n;
        if self.cache_valid && *x == self.cache_x {
            self.qdd.copy_from(&self.cache_qdd);
        } else {
            self.mechanics(x, false)?;
        }
        for j in 0..n {
            let qd = x[n + j];
            dx[j] = qd;
            dx[n + j] = self.qdd[j];
            dx[2 * n + j] =
                self.motors[j].current_rate(self.drives[j], self.voltage_v[j], x[2 * n + j], qd);
        }
        Ok(())
    }
}

/// The simulated arm with its motors and contact (spec §2, §5, §6).
pub struct Plant {
    sys: PlantSystem,
    rk: Rk4,
    x: DVector<f64>,
    x_prev: DVector<f64>,
    step_s: f64,
    /// Time at the last partial step or reset; t = t_base + full_steps·step.
    t_base_s: f64,
    full_steps: u64,
    contact_eval: ContactEval,
    counters: PlantCounters,
    sensor_model: SensorModel,
}

impl std::fmt::Debug for Plant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plant")
            .field("t_s", &self.t_s())
            .field("x", &self.x.as_slice())
            .field("contact", &self.contact_eval)
            .field("counters", &self.counters)
            .finish()
    }
}

impl Plant {
    /// A plant at q = q̇ = i = 0, t = 0 (use [`Plant::set_state`] or [`Plant::reset_to_start`]).
    /// Motors are in the model's joint order; drives enabled; gravity on; voltages zero.
    pub fn new(
        model: Box<dyn ArmDynamics + Send>,
        motors: Vec<Motor>,
        contact: Contact,
        step_s: f64,
        sensors: &SensorConfig,
    ) -> Result<Plant, PlantError> {
        let n = model.dof();
        if motors.len() != n {
            return Err(PlantError::MotorCount {
                model: n,
                motors: motors.len(),
            });
        }
        if !(step_s.is_finite() && step_s > 0.0) {
            return Err(PlantError::config(
                "plant.step_s",
                format!("must be finite and > 0, got {step_s}"),
            ));
        }
        let sys = PlantSystem {
            model,
            drives: vec![DriveState::Enabled; n],
            motors,
            contact,
            gravity: true,
            n,
            voltage_v: DVector::zeros(n),
            t_s: 0.0,
            q: DVector::zeros(n),
            qd: DVector::zeros(n),
            cur: DVector::zeros(n),
            d: DMatrix::zeros(n, n),
            h: DVector::zeros(n),
            g: DVector::zeros(n),
            qdd: DVector::zeros(n),
            w: DVector::zeros(n),
            jn: DVector::zeros(n),
            jv: DMatrix::zeros(3, n),
            p: Vector3::zeros(),
            jdq: Vector3::zeros(),
            cache_valid: false,
            cache_x: DVector::zeros(3 * n),
            cache_qdd: DVector::zeros(n),
            cache_contact: ContactEval::default(),
        };
        let mut plant = Plant {
            sys,
            rk: Rk4::new(3 * n),
            x: DVector::zeros(3 * n),
            x_prev: DVector::zeros(3 * n),
            step_s,
            t_base_s: 0.0,
            full_steps: 0,
            contact_eval: ContactEval::default(),
            counters: PlantCounters::default(),
            sensor_model: SensorModel::new(sensors),
        };
        plant.contact_eval = plant.sys.evaluate(&plant.x)?;
        Ok(plant)
    }

    /// Number of joints n.
    pub fn dof(&self) -> usize {
        self.sys.n
    }

    /// Integration step (s).
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// Plant time (s).
    pub fn t_s(&self) -> f64 {
        self.t_base_s + self.full_steps as f64 * self.step_s
    }

    /// The motors.
    pub fn motors(&self) -> &[Motor] {
        &self.sys.motors
    }

    /// The contact model.
    pub fn contact(&self) -> &Contact {
        &self.sys.contact
    }

    /// The arm model (e.g. for forward kinematics).
    pub fn model_mut(&mut self) -> &mut (dyn ArmDynamics + Send) {
        &mut *self.sys.model
    }

    /// Replace the arm's dynamics at the current instant (a payload picked up: the state
    /// (q, q̇, i) is kept, so the load is attached moving with the tool, without impact) and
    /// return the previous model, so that the caller decides when it is dropped (not inside a
    /// real-time cycle). The contact and the sensors are re-evaluated with the new model. A
    /// model with another number of joints is refused and the plant is left unchanged.
    pub fn replace_model(
        &mut self,
        model: Box<dyn ArmDynamics + Send>,
    ) -> Result<Box<dyn ArmDynamics + Send>, PlantError> {
        if model.dof() != self.sys.n {
            return Err(PlantError::MotorCount {
                model: model.dof(),
                motors: self.sys.n,
            });
        }
        let old = std::mem::replace(&mut self.sys.model, model);
        if let Err(e) = self.refresh() {
            let new = std::mem::replace(&mut self.sys.model, old);
            drop(new);
            let _ = self.refresh();
            return Err(e);
        }
        Ok(old)
    }

    /// Counters.
    pub fn counters(&self) -> PlantCounters {
        self.counters
    }

    /// The contact at the current state (true values).
    pub fn contact_state(&self) -> ContactEval {
        self.contact_eval
    }

    /// Joint positions.
    pub fn q(&self) -> &[f64] {
        &self.x.as_slice()[..self.sys.n]
    }

    /// Joint velocities.
    pub fn qd(&self) -> &[f64] {
        let n = self.sys.n;
        &self.x.as_slice()[n..2 * n]
    }

    /// Motor currents (A).
    pub fn current_a(&self) -> &[f64] {
        let n = self.sys.n;
        &self.x.as_slice()[2 * n..]
    }

    /// The voltages applied during the last step (after saturation), V.
    pub fn applied_voltages_v(&self) -> &[f64] {
        self.sys.voltage_v.as_slice()
    }

    /// The state (q, q̇, i) (copies).
    pub fn state(&self) -> PlantState {
        PlantState {
            q: DVector::from_column_slice(self.q()),
            qd: DVector::from_column_slice(self.qd()),
            current_a: DVector::from_column_slice(self.current_a()),
        }
    }

    /// Gravity from the model on (default) or off.
    pub fn set_gravity(&mut self, on: bool) -> Result<(), PlantError> {
        self.sys.gravity = on;
        self.refresh()
    }

    /// Whether gravity acts.
    pub fn gravity(&self) -> bool {
        self.sys.gravity
    }

    /// Enable or disable (open-circuit) a drive. Disabling forces its current to zero.
    pub fn set_drive(&mut self, joint: usize, state: DriveState) -> Result<(), PlantError> {
        let n = self.sys.n;
        if joint >= n {
            return Err(PlantError::StateLength {
                name: "drive",
                expected: n,
                got: joint + 1,
            });
        }
        self.sys.drives[joint] = state;
        if state == DriveState::Disabled {
            self.x[2 * n + joint] = 0.0;
        }
        self.refresh()
    }

    /// State of a drive (`None` for a joint index out of range).
    pub fn drive(&self, joint: usize) -> Option<DriveState> {
        self.sys.drives.get(joint).copied()
    }

    /// Sets (q, q̇, i); currents of disabled drives stay zero. Time is unchanged.
    pub fn set_state(
        &mut self,
        q: &[f64],
        qd: &[f64],
        current_a: &[f64],
    ) -> Result<(), PlantError> {
        let n = self.sys.n;
        for (name, v) in [("q", q), ("qd", qd), ("current_a", current_a)] {
            if v.len() != n {
                return Err(PlantError::StateLength {
                    name,
                    expected: n,
                    got: v.len(),
                });
            }
            if let Some((joint, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(PlantError::NonFiniteState { name, joint, value });
            }
        }
        self.x_prev.copy_from(&self.x);
        self.x.as_mut_slice()[..n].copy_from_slice(q);
        self.x.as_mut_slice()[n..2 * n].copy_from_slice(qd);
        self.x.as_mut_slice()[2 * n..].copy_from_slice(current_a);
        for j in 0..n {
            if self.sys.drives[j] == DriveState::Disabled {
                self.x[2 * n + j] = 0.0;
            }
        }
        if let Err(e) = self.refresh() {
            self.x.copy_from(&self.x_prev);
            let _ = self.refresh();
            return Err(e);
        }
        Ok(())
    }

    /// Sets the plant time (s).
    pub fn set_time(&mut self, t_s: f64) -> Result<(), PlantError> {
        if !t_s.is_finite() {
            return Err(PlantError::InvalidDuration(t_s));
        }
        self.t_base_s = t_s;
        self.full_steps = 0;
        self.sys.t_s = t_s;
        Ok(())
    }

    /// Computes the start of the task (spec §4, [`initial_state`]) with this plant's model,
    /// motors, contact and gravity, and moves the plant there at t = 0. The configured
    /// voltages are set to the equilibrium voltages (u = R i(0)).
    pub fn reset_to_start(
        &mut self,
        task: &hfpc_task::TaskConfig,
        options: &InitialStateOptions,
    ) -> Result<InitialState, PlantError> {
        let mut opts = options.clone();
        opts.gravity = self.sys.gravity;
        let s = initial_state(
            &mut *self.sys.model,
            &self.sys.motors,
            &self.sys.contact,
            task,
            &opts,
        )?;
        self.set_state(s.q.as_slice(), s.qd.as_slice(), s.current_a.as_slice())?;
        self.sys.voltage_v.copy_from(&s.voltages_v);
        self.set_time(0.0)?;
        Ok(s)
    }

    fn refresh(&mut self) -> Result<(), PlantError> {
        self.sys.t_s = self.t_s();
        self.sys.cache_valid = false;
        self.contact_eval = self.sys.evaluate(&self.x)?;
        Ok(())
    }

    /// Validates a command and loads the (saturated) voltages; counts refusals and clamps.
    fn load_command(&mut self, voltages_v: &[f64]) -> Result<(), PlantError> {
        let n = self.sys.n;
        if voltages_v.len() != n {
            self.counters.refused_commands += 1;
            return Err(PlantError::VoltageCount {
                expected: n,
                got: voltages_v.len(),
            });
        }
        if let Some((joint, &value)) = voltages_v.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            self.counters.refused_commands += 1;
            return Err(PlantError::NonFiniteVoltage { joint, value });
        }
        for (j, &u) in voltages_v.iter().enumerate() {
            let (u_sat, clamped) = self.sys.motors[j].saturate(u);
            self.sys.voltage_v[j] = u_sat;
            if clamped {
                self.counters.saturated_commands += 1;
            }
        }
        Ok(())
    }

    /// One RK4 step of length `h` with the loaded voltages.
    fn integrate(&mut self, h: f64, full: bool) -> Result<(), PlantError> {
        let n = self.sys.n;
        self.x_prev.copy_from(&self.x);
        self.sys.t_s = self.t_s();
        let result = self.rk.step(&mut self.sys, &mut self.x, h);
        if let Err(e) = result {
            self.x.copy_from(&self.x_prev);
            return Err(e);
        }
        if !self.x.iter().all(|v| v.is_finite()) {
            self.x.copy_from(&self.x_prev);
            return Err(PlantError::Diverged { t_s: self.t_s() });
        }
        for j in 0..n {
            if self.sys.drives[j] == DriveState::Disabled {
                self.x[2 * n + j] = 0.0;
            } else if self.x[2 * n + j].abs() > self.sys.motors[j].current_limit_a {
                // Over-current protection: the drive faults to open circuit.
                self.sys.drives[j] = DriveState::Disabled;
                self.x[2 * n + j] = 0.0;
                self.counters.current_faults += 1;
            }
        }
        if full {
            self.full_steps += 1;
        } else {
            self.t_base_s = self.t_s() + h;
            self.full_steps = 0;
        }
        self.sys.t_s = self.t_s();
        match self.sys.evaluate(&self.x) {
            Ok(eval) => self.contact_eval = eval,
            Err(e) => {
                // Keep the plant consistent: undo the step.
                self.x.copy_from(&self.x_prev);
                if full {
                    self.full_steps -= 1;
                }
                let _ = self.refresh();
                return Err(e);
            }
        }
        self.counters.steps += 1;
        if self.contact_eval.lost {
            self.counters.contact_loss_samples += 1;
        }
        Ok(())
    }

    /// One integration step of `plant.step_s` with `voltages_v` held (ZOH, spec §6).
    /// NaN/inf commands are refused (error, counted, state untouched); values beyond the
    /// supply are clamped and counted.
    pub fn step(&mut self, voltages_v: &[f64]) -> Result<(), PlantError> {
        self.load_command(voltages_v)?;
        self.integrate(self.step_s, true)
    }

    /// Holds `voltages_v` for `duration_s`: whole steps, then one shorter step for any
    /// remainder (> 1e-9 step).
    pub fn advance(&mut self, voltages_v: &[f64], duration_s: f64) -> Result<(), PlantError> {
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(PlantError::InvalidDuration(duration_s));
        }
        self.load_command(voltages_v)?;
        let ratio = duration_s / self.step_s;
        let mut full = ratio.floor();
        if ratio - full > 1.0 - 1e-9 {
            full += 1.0;
        }
        for _ in 0..(full as u64) {
            self.integrate(self.step_s, true)?;
        }
        let rest = duration_s - full * self.step_s;
        if rest > 1e-9 * self.step_s {
            self.integrate(rest, false)?;
        }
        Ok(())
    }

    /// Sensor reading into a preallocated `out` (no allocation): true values plus the
    /// configured noise and quantisation.
    pub fn read_sensors(&mut self, out: &mut SensorReading) {
        let n = self.sys.n;
        out.t_s = self.t_s();
        if out.q.len() != n {
            *out = SensorReading::zeros(n);
        }
        out.q.copy_from(&self.x.rows(0, n));
        out.qd.copy_from(&self.x.rows(n, n));
        out.current_a.copy_from(&self.x.rows(2 * n, n));
        out.normal_force_n = self.contact_eval.force_n;
        out.penetration_m = -self.contact_eval.signed_distance_m;
        out.in_contact = self.contact_eval.in_contact;
        self.sensor_model.apply(out);
    }

    /// Sensor reading (allocates; see [`Plant::read_sensors`] for the loop).
    pub fn sensors(&mut self) -> SensorReading {
        let mut r = SensorReading::zeros(self.sys.n);
        self.read_sensors(&mut r);
        r
    }

    /// True tool point p(q) (m, world).
    pub fn tool_point_m(&mut self) -> Vector3<f64> {
        let n = self.sys.n;
        let s = &mut self.sys;
        s.q.copy_from(&self.x.rows(0, n));
        s.qd.copy_from(&self.x.rows(n, n));
        s.model
            .tool_point(&s.q, &s.qd, &mut s.p, &mut s.jv, &mut s.jdq);
        s.p
    }

    /// Kinetic energy ½q̇ᵀ(D + diag(N²J_m))q̇ (J).
    pub fn kinetic_energy_j(&mut self) -> f64 {
        let n = self.sys.n;
        let s = &mut self.sys;
        s.q.copy_from(&self.x.rows(0, n));
        s.qd.copy_from(&self.x.rows(n, n));
        s.model.mass_matrix(&s.q, &mut s.d);
        let mut e = 0.0;
        for i in 0..n {
            e += 0.5 * s.motors[i].reflected_inertia() * s.qd[i] * s.qd[i];
            for j in 0..n {
                e += 0.5 * s.qd[i] * s.d[(i, j)] * s.qd[j];
            }
        }
        e
    }

    /// Magnetic energy ½Σ L i² (J).
    pub fn magnetic_energy_j(&self) -> f64 {
        self.sys
            .motors
            .iter()
            .zip(self.current_a())
            .map(|(m, i)| 0.5 * m.inductance_h * i * i)
            .sum()
    }
}
