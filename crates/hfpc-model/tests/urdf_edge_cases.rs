//! Robot descriptions as Pinocchio reads them (small fixtures derived from
//! `tests/fixtures/two_link.urdf`): a massless base welded to the world carrying an inertia
//! (loads nothing), point-mass sensor links (load their mass), a massless link with a rotational
//! inertia on a moving body (lumped onto it); refused, naming the element: a revolute or
//! prismatic joint without `<limit>`, a `<mimic>` joint, a file without links.

use hfpc_model::{load_urdf_str, Model, ModelError};
use nalgebra::{Matrix3, Vector3};

const TWO_LINK: &str = include_str!("fixtures/two_link.urdf");

fn load(text: &str) -> Result<Model, ModelError> {
    load_urdf_str(text, &[])
}

/// The reference with `extra` inserted before `</robot>`.
fn with(extra: &str) -> String {
    TWO_LINK.replace("</robot>", &format!("{extra}\n</robot>"))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn a_massless_base_welded_to_the_world_with_an_inertia_loads_nothing() {
    // As robot bases often are: mass 0, a nonzero rotational inertia, fixed to the world.
    let text = with(
        r#"<joint name="base_weld" type="fixed"><parent link="world"/><child link="base"/></joint>
           <link name="base"><inertial><mass value="0"/>
             <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.5"/></inertial></link>"#,
    );
    let m = load(&text).expect("Pinocchio loads it");
    let r = load(TWO_LINK).unwrap();
    assert_eq!(m.nv(), 2);
    assert!(m.fixed_joints.contains(&"base_weld".to_string()));
    // Lumped onto the world: the moving bodies are those of the reference, exactly.
    assert_eq!(m.inertias, r.inertias);
    // It is still a link of the model (a frame to place things on).
    assert!(m.links.iter().any(|l| l.name == "base" && l.body.is_none()));
}

#[test]
fn point_mass_sensor_links_load_their_mass_on_the_body_they_are_welded_to() {
    // A force sensor of 0.2 kg at the tip of l2, a point mass (zero inertia tensor).
    let text = with(
        r#"<joint name="sensor_weld" type="fixed"><parent link="l2"/><child link="sensor"/>
             <origin xyz="0.2 0 0" rpy="0 0 0"/></joint>
           <link name="sensor"><inertial><mass value="0.2"/>
             <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>"#,
    );
    let m = load(&text).expect("Pinocchio loads it");
    let r = load(TWO_LINK).unwrap();
    let (a, b) = (&m.inertias[1], &r.inertias[1]);
    assert!(close(a.mass, b.mass + 0.2), "{} vs {}", a.mass, b.mass);
    // First moment: + m c with c = (0.2, 0, 0) in the body frame.
    assert!(close(a.h.x, b.h.x + 0.2 * 0.2));
    // Rotational inertia about the body origin: + m (|c|² I − c cᵀ) (parallel axes, I_c = 0).
    let c = Vector3::new(0.2, 0.0, 0.0);
    let di: Matrix3<f64> = (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * 0.2;
    let want = b.i_o + di;
    for k in 0..9 {
        assert!(close(a.i_o[k], want[k]), "{} vs {}", a.i_o, want);
    }
    assert_eq!(m.inertias[0], r.inertias[0]);
}

#[test]
fn a_massless_link_with_an_inertia_on_a_moving_body_is_lumped_onto_it() {
    let text = with(
        r#"<joint name="flywheel_weld" type="fixed"><parent link="l1"/><child link="flywheel"/></joint>
           <link name="flywheel"><inertial><mass value="0"/>
             <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.002"/></inertial></link>"#,
    );
    let m = load(&text).unwrap();
    let r = load(TWO_LINK).unwrap();
    let (a, b) = (&m.inertias[0], &r.inertias[0]);
    assert_eq!(a.mass, b.mass);
    assert_eq!(a.h, b.h);
    assert!(close(a.i_o[(2, 2)], b.i_o[(2, 2)] + 0.002));
    assert!(close(a.i_o[(0, 0)], b.i_o[(0, 0)] + 0.001));
}

#[test]
fn an_inertia_with_a_negative_principal_moment_is_still_refused() {
    let text = with(
        r#"<joint name="bad_weld" type="fixed"><parent link="l1"/><child link="bad"/></joint>
           <link name="bad"><inertial><mass value="0"/>
             <inertia ixx="-0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>"#,
    );
    match load(&text) {
        Err(e @ ModelError::InertiaNotPositiveDefinite { .. }) => {
            assert!(e.to_string().contains("'bad'"), "{e}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_revolute_or_prismatic_joint_without_limit_is_refused_naming_it() {
    for kind in ["revolute", "prismatic"] {
        let text = TWO_LINK
            .replacen(
                r#"<joint name="j2" type="revolute">"#,
                &format!(r#"<joint name="j2" type="{kind}">"#),
                1,
            )
            .replacen(
                r#"    <limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
  <link name="l2">"#,
                r#"  </joint>
  <link name="l2">"#,
                1,
            );
        assert!(text.matches("<limit").count() == 1, "fixture edit failed");
        let e = load(&text).expect_err("refused");
        assert_eq!(
            e,
            ModelError::MissingLimit {
                joint: "j2".into(),
                kind: if kind == "revolute" {
                    "revolute"
                } else {
                    "prismatic"
                },
            }
        );
        let msg = e.to_string();
        assert!(msg.contains("'j2'") && msg.contains("<limit>"), "{msg}");
    }
    // A continuous joint needs none.
    let text = TWO_LINK
        .replacen(
            r#"<joint name="j2" type="revolute">"#,
            r#"<joint name="j2" type="continuous">"#,
            1,
        )
        .replacen(
            r#"<limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
  <link name="l2">"#,
            r#"</joint>
  <link name="l2">"#,
            1,
        );
    let m = load(&text).expect("continuous without limit");
    assert!(m.joints[1].lower == f64::NEG_INFINITY && m.joints[1].upper == f64::INFINITY);
}

#[test]
fn a_mimic_joint_is_refused_not_ignored() {
    let text = TWO_LINK.replacen(
        r#"    <axis xyz="0 1 0"/>"#,
        r#"    <axis xyz="0 1 0"/>
    <mimic joint="j1" multiplier="2" offset="0"/>"#,
        1,
    );
    let e = load(&text).expect_err("refused");
    assert_eq!(
        e,
        ModelError::Mimic {
            joint: "j2".into(),
            mimicked: "j1".into()
        }
    );
    assert!(e.to_string().contains("<mimic>"), "{e}");
}

#[test]
fn a_file_without_links_says_so() {
    let e = load(r#"<?xml version="1.0"?><robot name="empty"></robot>"#).expect_err("refused");
    assert_eq!(
        e,
        ModelError::NoLinks {
            robot: "empty".into()
        }
    );
    assert!(e.to_string().contains("no <link>"), "{e}");
}
