//! Time per call of the rigid-body algorithms next to native Pinocchio, measured in the same
//! run: `cargo bench --bench dynamics`. Hand-written harness (criterion cannot print an anchor).
//!
//! Protocol, identical on both sides:
//! - robots: paper4dof with joint4 locked (3 dof) and all four joints, arm6dof (UR5-like),
//!   arm7dof (Panda-like), and the public descriptions of the UR5 (ur5.urdf, ur_description)
//!   and the Franka Panda with its hand (panda.urdf, franka_description), from config/robots/;
//! - a sequence of K = 16 random states (q within the joint limits, q̇, q̈, τ), written to a file
//!   that the Pinocchio probe reads: call k of a batch uses state k mod K, so consecutive calls
//!   never share a q and hfpc's placement cache (which only skips a recomputation at a bit-equal
//!   q) never serves a call;
//! - per algorithm the batch size is chosen once so that hfpc's batch takes ≈ 20 ms, and both
//!   sides then run batches of exactly that many calls;
//! - 5 rounds × 7 batch pairs per algorithm, hfpc's batch and Pinocchio's back to back in
//!   alternating order, so a phase of the shared machine hits both alike; each pair gives a
//!   ratio. Each round runs on a new Pinocchio process and a new hfpc workspace (allocated
//!   after a block whose size depends on the round): a call's time depends on where its data
//!   fall against pages and cache sets, and on the process's address-space layout, which a
//!   single process or allocation would fix for the whole run: one draw of the layout per
//!   robot and side (docs/performance.md "Rounds on new layouts"). Printed: the median batch
//!   time of each side, the median of the per-pair ratios and the range of the rounds' median
//!   ratios.
//!
//! Pinocchio 4.1 (pip `pin`) is compiled from its headers with `-O3 -march=native` once, cached
//! under the target directory (benches/anchors/pinocchio/). If it cannot be built or started
//! the bench prints hfpc's times, says why, and exits with status 1: there is no fallback figure.
//!
//! Arguments after `--` restrict the run: robot names (`ur5`, `paper4dof-3dof`, …) and Pinocchio
//! request names (`crba` also selects `crba_world` and `crba_sym`), e.g.
//! `cargo bench --bench dynamics -- crba regressor arm7dof`.

mod anchors;

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use anchors::machine_state;
use anchors::pinocchio_anchor::{self, Pinocchio, Prepared};
use hfpc_dynamics::{
    aba, compute_coriolis_matrix, compute_frame_jacobian, crba, forward_kinematics,
    frame_placement, joint_torque_regressor, rnea, Arm, ArmDynamics, Data,
};
use hfpc_model::{load_urdf, JointLock, Model};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STATES: usize = 16;
const BATCH_S: f64 = 0.02;
const ROUNDS: usize = 5;
const PAIRS: usize = 7;
/// Step of the block allocated before each round's hfpc workspace: 1 kB plus a cache line, so
/// that the rounds' workspaces start at different offsets within a page.
const SHIFT_BYTES: usize = 1024 + 64;

/// hfpc's algorithms, each paired with the Pinocchio call(s) it is compared with.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Alg {
    Fk,
    Jacobian,
    Rnea,
    Crba,
    Aba,
    Regressor,
    Coriolis,
}

/// (row label, hfpc algorithm, Pinocchio request of pinbench.cpp).
const ROWS: [(&str, Alg, &str); 9] = [
    ("FK + frame placement", Alg::Fk, "fk"),
    ("frame Jacobian (LWA)", Alg::Jacobian, "jacobian"),
    ("RNEA", Alg::Rnea, "rnea"),
    ("ABA", Alg::Aba, "aba"),
    ("Coriolis matrix", Alg::Coriolis, "coriolis"),
    ("CRBA vs crba (upper tri.)", Alg::Crba, "crba"),
    ("CRBA vs crba WORLD (upper)", Alg::Crba, "crba_world"),
    ("CRBA vs crba + symmetrize", Alg::Crba, "crba_sym"),
    ("regressor (n × 10n)", Alg::Regressor, "regressor"),
];

struct Robot {
    name: &'static str,
    urdf: &'static str,
    locks: &'static [&'static str],
    base_params: Option<&'static str>,
}

const ROBOTS: [Robot; 6] = [
    Robot {
        name: "paper4dof-3dof",
        urdf: "config/robots/paper4dof.urdf",
        locks: &["joint4=0"],
        base_params: Some("config/robots/paper4dof.base_params.toml"),
    },
    Robot {
        name: "paper4dof-4dof",
        urdf: "config/robots/paper4dof.urdf",
        locks: &[],
        base_params: None,
    },
    Robot {
        name: "arm6dof",
        urdf: "config/robots/arm6dof.urdf",
        locks: &[],
        base_params: None,
    },
    Robot {
        name: "arm7dof",
        urdf: "config/robots/arm7dof.urdf",
        locks: &[],
        base_params: None,
    },
    Robot {
        name: "ur5",
        urdf: "config/robots/ur5.urdf",
        locks: &[],
        base_params: None,
    },
    Robot {
        name: "panda",
        urdf: "config/robots/panda.urdf",
        locks: &[],
        base_params: None,
    },
];

struct State {
    q: DVector<f64>,
    qd: DVector<f64>,
    qdd: DVector<f64>,
    tau: DVector<f64>,
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn states(model: &Model, seed: u64) -> Vec<State> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = model.nv();
    (0..STATES)
        .map(|_| {
            let q = DVector::from_fn(n, |i, _| {
                let j = &model.joints[i];
                let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() && j.lower < j.upper {
                    (j.lower, j.upper)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                rng.gen_range(lo..hi)
            });
            let mut uniform = |a: f64| DVector::from_fn(n, |_, _| rng.gen_range(-a..a));
            State {
                q,
                qd: uniform(2.0),
                qdd: uniform(2.0),
                tau: uniform(20.0),
            }
        })
        .collect()
}

/// The states as pinbench.cpp reads them (Rust's shortest round-trip decimal form).
fn seq_text(states: &[State], n: usize) -> String {
    let mut s = format!("{} {n}\n", states.len());
    for st in states {
        let all: Vec<String> = [&st.q, &st.qd, &st.qdd, &st.tau]
            .iter()
            .flat_map(|v| v.iter().map(|x| format!("{x:?}")))
            .collect();
        s.push_str(&all.join(" "));
        s.push('\n');
    }
    s
}

struct Hfpc<'a> {
    model: &'a Model,
    data: Data,
    states: &'a [State],
    tool: usize,
    jac: DMatrix<f64>,
}

impl Hfpc<'_> {
    /// Mean time per call (µs) of `iters` calls, call k on state k mod K.
    fn batch(&mut self, alg: Alg, iters: usize) -> f64 {
        let (m, d, s, tool) = (self.model, &mut self.data, self.states, self.tool);
        let jac = &mut self.jac;
        let k_states = s.len();
        let t = Instant::now();
        match alg {
            Alg::Fk => {
                for k in 0..iters {
                    forward_kinematics(m, d, black_box(&s[k % k_states].q));
                    black_box(frame_placement(m, d, tool));
                }
            }
            Alg::Jacobian => {
                for k in 0..iters {
                    compute_frame_jacobian(m, d, black_box(&s[k % k_states].q), tool, jac);
                    black_box(&*jac);
                }
            }
            Alg::Rnea => {
                for k in 0..iters {
                    let st = &s[k % k_states];
                    black_box(rnea(m, d, black_box(&st.q), &st.qd, &st.qdd));
                }
            }
            Alg::Crba => {
                for k in 0..iters {
                    black_box(crba(m, d, black_box(&s[k % k_states].q)));
                }
            }
            Alg::Aba => {
                for k in 0..iters {
                    let st = &s[k % k_states];
                    black_box(aba(m, d, black_box(&st.q), &st.qd, &st.tau));
                }
            }
            Alg::Regressor => {
                for k in 0..iters {
                    let st = &s[k % k_states];
                    black_box(joint_torque_regressor(
                        m,
                        d,
                        black_box(&st.q),
                        &st.qd,
                        &st.qdd,
                    ));
                }
            }
            Alg::Coriolis => {
                for k in 0..iters {
                    let st = &s[k % k_states];
                    black_box(compute_coriolis_matrix(m, d, black_box(&st.q), &st.qd));
                }
            }
        }
        t.elapsed().as_secs_f64() / iters as f64 * 1e6
    }

    /// Batch size giving ≈ 20 ms (also the warm-up).
    fn calibrate(&mut self, alg: Alg) -> usize {
        let mut iters = 16;
        while self.batch(alg, iters) * 1e-6 * (iters as f64) < BATCH_S {
            iters *= 2;
        }
        iters
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn model_of(robot: &Robot) -> (Model, Vec<JointLock>) {
    let locks: Vec<JointLock> = robot
        .locks
        .iter()
        .map(|l| l.parse().expect("lock"))
        .collect();
    let model = load_urdf(root().join(robot.urdf), &locks).expect("robot URDF");
    (model, locks)
}

/// hfpc alone (no anchor): the same batches, without ratios.
fn hfpc_only(robot: &Robot, sel: &Selection) {
    let (model, _) = model_of(robot);
    let st = states(&model, 7);
    let n = model.nv();
    let mut h = Hfpc {
        tool: model.frame_id("tool_tip").expect("tool_tip"),
        model: &model,
        data: Data::new(&model),
        states: &st,
        jac: DMatrix::zeros(6, n),
    };
    println!("\n{} (n = {n}), hfpc only", robot.name);
    for (label, alg, _) in ROWS
        .iter()
        .filter(|r| r.2 != "crba_world" && r.2 != "crba_sym" && sel.row(r.2))
    {
        let iters = h.calibrate(*alg);
        let mut v: Vec<f64> = (0..PAIRS).map(|_| h.batch(*alg, iters)).collect();
        println!("{label:<28} {:>9.3} µs", median(&mut v));
    }
}

/// Robots and rows selected by the command line (everything when it names none of a kind).
struct Selection {
    robots: Vec<String>,
    rows: Vec<String>,
}

impl Selection {
    fn from_args() -> Result<Self, String> {
        let mut sel = Selection {
            robots: Vec::new(),
            rows: Vec::new(),
        };
        // Cargo passes `--bench` (and libtest-style flags) to every bench binary: skip flags.
        for a in std::env::args().skip(1).filter(|a| !a.starts_with('-')) {
            if ROBOTS.iter().any(|r| r.name == a) {
                sel.robots.push(a);
            } else if ROWS.iter().any(|r| r.2.starts_with(a.as_str())) {
                sel.rows.push(a);
            } else {
                return Err(format!(
                    "unknown argument {a:?}: not a robot ({}) nor an algorithm ({})",
                    ROBOTS.iter().map(|r| r.name).collect::<Vec<_>>().join(", "),
                    ROWS.iter().map(|r| r.2).collect::<Vec<_>>().join(", ")
                ));
            }
        }
        Ok(sel)
    }

    fn robot(&self, name: &str) -> bool {
        self.robots.is_empty() || self.robots.iter().any(|r| r == name)
    }

    fn row(&self, request: &str) -> bool {
        self.rows.is_empty() || self.rows.iter().any(|r| request.starts_with(r.as_str()))
    }
}

fn compare(robot: &Robot, pin: &Prepared, sel: &Selection) -> Result<(), String> {
    let (model, _) = model_of(robot);
    let n = model.nv();
    let st = states(&model, 7);
    let exported = pin.export(
        robot.name,
        &root().join(robot.urdf),
        &robot
            .locks
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>(),
        &seq_text(&st, n),
        n,
    )?;
    let mut h = Hfpc {
        tool: model.frame_id("tool_tip").expect("tool_tip"),
        model: &model,
        data: Data::new(&model),
        states: &st,
        jac: DMatrix::zeros(6, n),
    };
    let rows: Vec<_> = ROWS.iter().filter(|r| sel.row(r.2)).collect();
    let iters: Vec<usize> = rows.iter().map(|r| h.calibrate(r.1)).collect();
    // Per-pair samples: times per row, ratios per round and row.
    let mut hf = vec![Vec::new(); rows.len()];
    let mut pn = vec![Vec::new(); rows.len()];
    let mut ratio = vec![vec![Vec::new(); rows.len()]; ROUNDS]; // [round][row]
    for (round, ratio) in ratio.iter_mut().enumerate() {
        // A new layout on both sides (module doc).
        let shift = black_box(vec![0u8; 1 + SHIFT_BYTES * round]);
        h.data = Data::new(&model);
        h.jac = DMatrix::zeros(6, n);
        let mut p: Pinocchio = exported.spawn()?;
        for (r, &it) in rows.iter().zip(&iters) {
            p.batch(r.2, it)?; // Pinocchio's warm-up batch
        }
        for (ri, (_, alg, pin_alg)) in rows.iter().enumerate() {
            for pair in 0..PAIRS {
                let (a, b) = if (pair + round) % 2 == 0 {
                    let a = h.batch(*alg, iters[ri]);
                    (a, p.batch(pin_alg, iters[ri])?)
                } else {
                    let b = p.batch(pin_alg, iters[ri])?;
                    (h.batch(*alg, iters[ri]), b)
                };
                hf[ri].push(a);
                pn[ri].push(b);
                ratio[ri].push(a / b);
            }
        }
        drop(shift);
    }
    println!(
        "\n{} (n = {n}): µs per call, median of {} batches each side; ratio = hfpc ÷ Pinocchio",
        robot.name,
        ROUNDS * PAIRS
    );
    println!(
        "{:<28} {:>9} {:>11} {:>8} {:>16} {:>9}",
        "algorithm", "hfpc", "Pinocchio", "ratio", "rounds' ratios", "calls"
    );
    for (ri, (label, _, _)) in rows.iter().enumerate() {
        let mut all: Vec<f64> = ratio.iter().flat_map(|r| r[ri].iter().copied()).collect();
        let mut per_round: Vec<f64> = ratio.iter_mut().map(|r| median(&mut r[ri])).collect();
        per_round.sort_by(f64::total_cmp);
        println!(
            "{label:<28} {:>9.3} {:>11.3} {:>8.2} {:>7.2} – {:<6.2} {:>9}",
            median(&mut hf[ri]),
            median(&mut pn[ri]),
            median(&mut all),
            per_round[0],
            per_round[ROUNDS - 1],
            iters[ri]
        );
    }
    if let (Some(params), true) = (robot.base_params, sel.row("regressor")) {
        // hfpc's named base regressor has no Pinocchio counterpart: printed alone.
        let locks: Vec<JointLock> = robot.locks.iter().map(|l| l.parse().unwrap()).collect();
        let mut arm = Arm::from_files(
            &root().join(robot.urdf),
            &locks,
            None,
            Some(&root().join(params)),
        )
        .expect("arm");
        let mut y = DMatrix::zeros(n, arm.num_base_params());
        let mut v: Vec<f64> = (0..PAIRS)
            .map(|_| {
                let t = Instant::now();
                for k in 0..10_000 {
                    let s = &st[k % STATES];
                    arm.base_regressor(black_box(&s.q), &s.qd, &s.qdd, &mut y);
                    black_box(&y);
                }
                t.elapsed().as_secs_f64() / 10_000.0 * 1e6
            })
            .collect();
        println!(
            "{:<28} {:>9.3} {:>11} (hfpc only: {} base columns)",
            "Arm::base_regressor",
            median(&mut v),
            "—",
            arm.num_base_params()
        );
    }
    Ok(())
}

fn main() {
    let sel = match Selection::from_args() {
        Ok(s) => s,
        Err(why) => {
            eprintln!("{why}");
            std::process::exit(2);
        }
    };
    println!("dynamics benchmark: hfpc vs native Pinocchio, interleaved in the same run");
    println!("machine at start: {}", machine_state());
    let pin = pinocchio_anchor::prepare();
    match &pin {
        Ok(p) => println!(
            "anchor: Pinocchio {} (C++ headers, g++ -O3 -march=native; hfpc: rustc release profile, no target-cpu)",
            p.version
        ),
        Err(why) => println!("Pinocchio anchor unavailable: {why}"),
    }
    let mut failed = pin.as_ref().err().cloned();
    for robot in ROBOTS.iter().filter(|r| sel.robot(r.name)) {
        match &pin {
            Ok(p) if failed.is_none() => {
                if let Err(why) = compare(robot, p, &sel) {
                    println!("Pinocchio anchor failed on {}: {why}", robot.name);
                    failed = Some(why);
                    hfpc_only(robot, &sel);
                }
            }
            _ => hfpc_only(robot, &sel),
        }
    }
    println!(
        "\nCRBA: hfpc writes the full symmetric D(q) (composite inertias in the body frames, as \
         Pinocchio's default crba, both triangles); Pinocchio's crba fills the upper triangle \
         only, so the \"+ symmetrize\" row is the like-for-like output."
    );
    println!("machine at end: {}", machine_state());
    if let Some(why) = failed {
        println!("no Pinocchio ratio for some robots: {why}");
        std::process::exit(1);
    }
}
