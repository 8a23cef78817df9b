//! Fixed sequence of dynamics calls for instruction counting (`valgrind --tool=callgrind`):
//! `dyn_calls ALG ROBOT CALLS` runs CALLS calls of ALG (`crba`, `regressor`, `fk`, `fkv`
//! (forward kinematics with velocities), `coriolis`, `mcg` (D, C and g in one pass), `aba`) on ROBOT
//! (`paper4dof-3dof`, `paper4dof`, `arm6dof`, `arm7dof`, `ur5`, `panda`), call k on state
//! k mod 16 of a fixed random sequence (q, q̇, q̈ uniform in ±2), so that, as in
//! `benches/dynamics.rs`, the placement cache never serves a call.

use std::hint::black_box;

use hfpc_dynamics::{
    aba, compute_coriolis_matrix, crba, forward_kinematics, forward_kinematics_velocity,
    frame_placement, joint_torque_regressor, mass_coriolis_gravity, Data,
};
use hfpc_model::load_urdf;
use nalgebra::DVector;
use rand::{Rng, SeedableRng};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: dyn_calls crba|regressor|fk|fkv|coriolis|mcg|aba ROBOT CALLS";
    let alg = args.get(1).ok_or(usage)?.as_str();
    let robot = args.get(2).ok_or(usage)?.as_str();
    let calls: usize = args.get(3).ok_or(usage)?.parse()?;
    let (file, locks) = match robot {
        "paper4dof-3dof" => ("paper4dof", vec!["joint4=0".parse()?]),
        r => (r, vec![]),
    };
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/robots");
    let model = load_urdf(format!("{root}/{file}.urdf"), &locks)?;
    let n = model.nv();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let states: Vec<[DVector<f64>; 3]> = (0..16)
        .map(|_| {
            let mut r = || DVector::from_fn(n, |_, _| rng.gen_range(-2.0..2.0));
            [r(), r(), r()]
        })
        .collect();
    let frame = model.frames.len() - 1;
    let mut data = Data::new(&model);
    let mut sum = 0.0;
    for k in 0..calls {
        let [q, qd, qdd] = &states[k % 16];
        match alg {
            "crba" => sum += crba(&model, &mut data, black_box(q))[(0, 0)],
            "regressor" => {
                sum += joint_torque_regressor(&model, &mut data, black_box(q), qd, qdd)[(0, 0)]
            }
            "fk" => {
                forward_kinematics(&model, &mut data, black_box(q));
                sum += frame_placement(&model, &data, frame).trans[0];
            }
            "fkv" => {
                forward_kinematics_velocity(&model, &mut data, black_box(q), qd);
                sum += data.v_w[n - 1].lin[0];
            }
            "coriolis" => {
                sum += compute_coriolis_matrix(&model, &mut data, black_box(q), qd)[(0, 0)]
            }
            "aba" => sum += aba(&model, &mut data, black_box(q), qd, qdd)[0],
            "mcg" => {
                mass_coriolis_gravity(&model, &mut data, &model.inertias, black_box(q), qd);
                sum += data.m[(0, 0)] + data.coriolis[(0, 0)] + data.tau[0];
            }
            _ => return Err(usage.into()),
        }
    }
    println!("{alg} {robot} {calls} calls, checksum {sum:e}");
    Ok(())
}
