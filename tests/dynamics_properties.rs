//! Properties of the generic algorithms, the closed-form cross-check, base parameters and the
//! typed model errors.

use hfpc::dynamics::closed_form::Paper4dof;
use hfpc::dynamics::{Arm, ArmDynamics, BaseParameters};
use hfpc::model::load_urdf;
use nalgebra::DVector;

fn urdf() -> std::path::PathBuf {
    concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/paper4dof.urdf").into()
}

#[test]
fn scratch_named() {
    let model = load_urdf(urdf(), &["joint4=0".parse().unwrap()]).unwrap();
    let b = BaseParameters::compute_default(&model);
    println!("pivots {:?}", b.pivots);
    println!("names {:?} values {}", b.names, b.values);
    let arm = Arm::from_files(
        &urdf(),
        &["joint4=0".parse().unwrap()],
        None,
        Some(
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/config/robots/paper4dof.base_params.toml"
            )
            .as_ref(),
        ),
    );
    match arm {
        Ok(a) => println!(
            "named {:?} vs spec {:?}",
            a.base_params(),
            Paper4dof::SPEC.pi()
        ),
        Err(e) => println!("ERR {e}"),
    }
    let _ = DVector::<f64>::zeros(1);
}
