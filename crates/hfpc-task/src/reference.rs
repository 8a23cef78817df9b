//! The reference trajectory along the triangle: position, velocity, acceleration and jerk in
//! the plane (spec §4; the backstepping of spec §7.2 needs all four).
//!
//! Two profiles ([`Profile`]):
//!
//! - **stop-and-go** (default, spec §4): hold at A for `hold_start_s`, then `laps` laps
//!   A→B→C→A. On each edge the speed rises from rest as V·S(τ/Ta), S(u) = 10u³ − 15u⁴ + 6u⁵,
//!   cruises at V and comes down to rest mirrored; the arc length on the ramp up is
//!   V·Ta·P(τ/Ta), P(u) = 2.5u⁴ − 3u⁵ + u⁶ (P′ = S), V·Ta/2 + V(τ − Ta) while cruising, and
//!   side − V·Ta·P((T_e − τ)/Ta) on the ramp down, edge time T_e = side/V + Ta. Then hold
//!   `hold_end_s` at A. Jerk is continuous (S″(0) = S″(1) = 0); the paper's numbers give corner
//!   times 0.5, 1.4, …, 5.9 s, end 6.2 s, peaks 0.25 m/s, 4.6875 m/s², 144.3 m/s³.
//! - **rounded**: the constant-speed polyline x_poly(t) (hold at A, then V along each edge,
//!   edge time side/V, then hold at A) through the 4th-order critically damped filter
//!   H(s) = 1/(τs + 1)⁴. It is evaluated in closed form, without any filter state: x_poly is A
//!   plus a sum of ramps Δv_k·max(0, t − t_k) at its velocity breakpoints t_k, so
//!   x(t) = A + Σ_k Δv_k·R(t − t_k) with the filter's ramp response (x = t/τ)
//!   R = τ[x − 4 + e^(−x)(4 + 3x + x² + x³/6)], R′ = 1 − e^(−x)(1 + x + x²/2 + x³/6),
//!   R″ = e^(−x)x³/(6τ), R‴ = e^(−x)(x²/2 − x³/6)/τ². Velocity, acceleration and jerk are the
//!   exact derivatives of the position (jerk continuous), any `t` can be sampled in any order,
//!   and the result is deterministic. The path lags the polyline by 4τ, cuts the corners and
//!   settles back at A (to e^(−hold_end/τ)-small residuals). Its corner times are the polyline's
//!   breakpoints t_k.
//!
//! Coordinates: in-plane x_p = R_c[0:2](p − C0) of the compliance frame (spec §4), see
//! [`Reference::frame`] to map to the world.

use super::{ComplianceFrame, TaskError, Triangle};
use crate::params::{Profile, TaskConfig};
use nalgebra::Vector2;

/// One sample of the reference, in-plane (compliance-frame coordinates about C0, SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    /// x_pd (m).
    pub position_m: Vector2<f64>,
    /// ẋ_pd (m/s).
    pub velocity_mps: Vector2<f64>,
    /// ẍ_pd (m/s²).
    pub acceleration_mps2: Vector2<f64>,
    /// x⃛_pd (m/s³).
    pub jerk_mps3: Vector2<f64>,
}

impl ReferenceSample {
    fn at_rest(position_m: Vector2<f64>) -> ReferenceSample {
        ReferenceSample {
            position_m,
            velocity_mps: Vector2::zeros(),
            acceleration_mps2: Vector2::zeros(),
            jerk_mps3: Vector2::zeros(),
        }
    }
}

/// A velocity breakpoint of the constant-speed polyline (rounded profile).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Knot {
    t_s: f64,
    dv_mps: Vector2<f64>,
}

/// The reference trajectory (spec §4). Built once; [`Reference::sample`] does not allocate.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    triangle: Triangle,
    profile: Profile,
    speed_mps: f64,
    ramp_time_s: f64,
    hold_start_s: f64,
    /// Time per edge (stop-and-go: side/V + Ta; rounded: side/V).
    edge_time_s: f64,
    edges: usize,
    tau_s: f64,
    corner_times_s: Vec<f64>,
    duration_s: f64,
    knots: Vec<Knot>,
    /// The excitation (a·d, ω = 2πf, ramp), when `task.excitation.amplitude_m` > 0.
    excitation: Option<(Vector2<f64>, f64, f64)>,
}

/// S(u) = 10u³ − 15u⁴ + 6u⁵ and its first two derivatives; P(u) = ∫S = 2.5u⁴ − 3u⁵ + u⁶.
#[inline]
fn quintic(u: f64) -> (f64, f64, f64, f64) {
    let u2 = u * u;
    let u3 = u2 * u;
    let p = u2 * u2 * (2.5 - 3.0 * u + u2);
    let s = u3 * (10.0 - 15.0 * u + 6.0 * u2);
    let ds = 30.0 * u2 * (1.0 - u) * (1.0 - u);
    let dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2);
    (p, s, ds, dds)
}

impl Reference {
    /// The reference of the task section (spec §4). Refuses, naming the key, non-finite or
    /// non-positive speed, ramp, filter time constant, negative holds, and (stop-and-go) an
    /// edge too short for its two ramps (side < V·Ta).
    pub fn from_config(task: &TaskConfig) -> Result<Reference, TaskError> {
        let triangle = Triangle::from_config(task)?;
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(TaskError::invalid(
                    key,
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        let non_negative = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(TaskError::invalid(
                    key,
                    format!("must be finite and >= 0, got {v}"),
                ))
            }
        };
        let speed = positive("task.speed_mps", task.speed_mps)?;
        let ramp = positive("task.ramp_time_s", task.ramp_time_s)?;
        let hold_start = non_negative("task.hold_start_s", task.hold_start_s)?;
        let hold_end = non_negative("task.hold_end_s", task.hold_end_s)?;
        let tau = positive("task.rounded_filter_tau_s", task.rounded_filter_tau_s)?;
        let side = triangle.side_m;
        let edges = 3 * task.laps as usize;

        let edge_time = match task.profile {
            Profile::StopAndGo => {
                if side < speed * ramp {
                    return Err(TaskError::invalid(
                        "task.ramp_time_s",
                        format!(
                            "the two speed ramps need side >= speed·ramp: {side} m < {speed} m/s · {ramp} s"
                        ),
                    ));
                }
                side / speed + ramp
            }
            Profile::Rounded => side / speed,
        };
        let corner_times_s: Vec<f64> = (0..=edges)
            .map(|k| hold_start + k as f64 * edge_time)
            .collect();
        let duration_s = hold_start + edges as f64 * edge_time + hold_end;

        let mut knots = Vec::new();
        if task.profile == Profile::Rounded && edges > 0 {
            let mut prev = Vector2::zeros();
            for (k, &t_s) in corner_times_s.iter().enumerate() {
                let v = if k < edges {
                    (triangle.vertex_in_plane(k + 1) - triangle.vertex_in_plane(k)) * (speed / side)
                } else {
                    Vector2::zeros()
                };
                knots.push(Knot {
                    t_s,
                    dv_mps: v - prev,
                });
                prev = v;
            }
        }

        let ex = &task.excitation;
        let amplitude = non_negative("task.excitation.amplitude_m", ex.amplitude_m)?;
        let excitation = if amplitude > 0.0 {
            let f = positive("task.excitation.frequency_hz", ex.frequency_hz)?;
            let ramp = positive("task.excitation.ramp_s", ex.ramp_s)?;
            if !ex.direction_deg.is_finite() {
                return Err(TaskError::invalid(
                    "task.excitation.direction_deg",
                    format!("must be finite, got {}", ex.direction_deg),
                ));
            }
            let a = ex.direction_deg.to_radians();
            Some((
                Vector2::new(a.cos(), a.sin()) * amplitude,
                2.0 * std::f64::consts::PI * f,
                ramp,
            ))
        } else {
            None
        };

        Ok(Reference {
            excitation,
            triangle,
            profile: task.profile,
            speed_mps: speed,
            ramp_time_s: ramp,
            hold_start_s: hold_start,
            edge_time_s: edge_time,
            edges,
            tau_s: tau,
            corner_times_s,
            duration_s,
            knots,
        })
    }

    /// End of the reference: holds plus laps (s); 6.2 s for the paper's task.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Times at which the reference is at a vertex (stop-and-go: at rest there; rounded: the
    /// polyline's breakpoints), first = end of the initial hold, last = arrival back at A.
    pub fn corner_times_s(&self) -> &[f64] {
        &self.corner_times_s
    }

    /// The triangle.
    pub fn triangle(&self) -> &Triangle {
        &self.triangle
    }

    /// The compliance frame the samples are expressed in (maps in-plane to world).
    pub fn frame(&self) -> &ComplianceFrame {
        &self.triangle.frame
    }

    /// The profile.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    /// The reference at time `t_s` (held at A before the start and after the end; a NaN time
    /// gives the initial point). No allocation.
    pub fn sample(&self, t_s: f64) -> ReferenceSample {
        let mut r = match self.profile {
            Profile::StopAndGo => self.sample_stop_and_go(t_s),
            Profile::Rounded => self.sample_rounded(t_s),
        };
        if let Some((ad, w, ramp)) = self.excitation {
            if t_s > 0.0 {
                // x_e = a d e(t) sin ωt with the quintic envelope e and its derivatives
                // (product rule up to the jerk).
                let u = (t_s / ramp).min(1.0);
                let (e, e1, e2, e3) = if u < 1.0 {
                    let u2 = u * u;
                    (
                        u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
                        30.0 * u2 * (1.0 - u) * (1.0 - u) / ramp,
                        60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (ramp * ramp),
                        60.0 * (1.0 - 6.0 * u + 6.0 * u2) / (ramp * ramp * ramp),
                    )
                } else {
                    (1.0, 0.0, 0.0, 0.0)
                };
                let (sn, cs) = (w * t_s).sin_cos();
                r.position_m += ad * (e * sn);
                r.velocity_mps += ad * (e1 * sn + e * w * cs);
                r.acceleration_mps2 += ad * (e2 * sn + 2.0 * e1 * w * cs - e * w * w * sn);
                r.jerk_mps3 +=
                    ad * (e3 * sn + 3.0 * e2 * w * cs - 3.0 * e1 * w * w * sn - e * w * w * w * cs);
            }
        }
        r
    }

    /// Arc length along an edge and its three derivatives at time τ ∈ [0, T_e] into the edge.
    fn edge_profile(&self, tau: f64) -> (f64, f64, f64, f64) {
        let v = self.speed_mps;
        let ta = self.ramp_time_s;
        let te = self.edge_time_s;
        if tau < ta {
            let (p, s, ds, dds) = quintic(tau / ta);
            (v * ta * p, v * s, v / ta * ds, v / (ta * ta) * dds)
        } else if tau <= te - ta {
            (0.5 * v * ta + v * (tau - ta), v, 0.0, 0.0)
        } else {
            let (p, s, ds, dds) = quintic(((te - tau) / ta).max(0.0));
            (
                self.triangle.side_m - v * ta * p,
                v * s,
                -v / ta * ds,
                v / (ta * ta) * dds,
            )
        }
    }

    fn sample_stop_and_go(&self, t_s: f64) -> ReferenceSample {
        let start = self.triangle.vertex_in_plane(0);
        let rel = t_s - self.hold_start_s;
        if rel.is_nan() || rel <= 0.0 || self.edges == 0 {
            return ReferenceSample::at_rest(start);
        }
        let k = (rel / self.edge_time_s).floor();
        if k >= self.edges as f64 {
            return ReferenceSample::at_rest(self.triangle.vertex_in_plane(self.edges));
        }
        let k_idx = k as usize;
        let tau = (rel - k * self.edge_time_s).clamp(0.0, self.edge_time_s);
        let from = self.triangle.vertex_in_plane(k_idx);
        let to = self.triangle.vertex_in_plane(k_idx + 1);
        let dir = (to - from) / self.triangle.side_m;
        let (s, sd, sdd, sddd) = self.edge_profile(tau);
        ReferenceSample {
            position_m: from + dir * s,
            velocity_mps: dir * sd,
            acceleration_mps2: dir * sdd,
            jerk_mps3: dir * sddd,
        }
    }

    fn sample_rounded(&self, t_s: f64) -> ReferenceSample {
        let mut out = ReferenceSample::at_rest(self.triangle.vertex_in_plane(0));
        let tau = self.tau_s;
        for knot in &self.knots {
            let dt = t_s - knot.t_s;
            if dt.is_nan() || dt <= 0.0 {
                // Knots are in increasing time order.
                break;
            }
            let x = dt / tau;
            let e = (-x).exp();
            let x2 = x * x;
            let x3 = x2 * x;
            let r0 = tau * (x - 4.0 + e * (4.0 + 3.0 * x + x2 + x3 / 6.0));
            let r1 = 1.0 - e * (1.0 + x + 0.5 * x2 + x3 / 6.0);
            let r2 = e * x3 / (6.0 * tau);
            let r3 = e * (0.5 * x2 - x3 / 6.0) / (tau * tau);
            out.position_m += knot.dv_mps * r0;
            out.velocity_mps += knot.dv_mps * r1;
            out.acceleration_mps2 += knot.dv_mps * r2;
            out.jerk_mps3 += knot.dv_mps * r3;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_task(profile: Profile) -> TaskConfig {
        TaskConfig {
            plane_normal: [2.0, 1.0, 1.0],
            plane_offset: 1.0,
            triangle_centroid_m: [-0.26, -0.13, -0.35],
            triangle_side_m: 0.2,
            first_vertex_angle_deg: -90.0,
            profile,
            speed_mps: 0.25,
            ramp_time_s: 0.1,
            hold_start_s: 0.5,
            hold_end_s: 0.3,
            laps: 2,
            rounded_filter_tau_s: 0.01,
            desired_force_n: 10.0,
            excitation: Default::default(),
        }
    }

    /// The excitation's derivatives are those of its position (central differences), and it
    /// starts from rest.
    #[test]
    fn excitation_derivatives_are_consistent() {
        let mut task = paper_task(Profile::StopAndGo);
        task.excitation.amplitude_m = 0.002;
        let r = Reference::from_config(&task).unwrap();
        let plain = Reference::from_config(&paper_task(Profile::StopAndGo)).unwrap();
        let s0 = r.sample(1e-9);
        assert!(s0.velocity_mps.norm() < 1e-9 && s0.acceleration_mps2.norm() < 1e-6);
        let h = 1e-6;
        for t in [0.1, 0.3, 0.7, 2.0] {
            let (a, b, c) = (r.sample(t - h), r.sample(t), r.sample(t + h));
            let d1 = (c.position_m - a.position_m) / (2.0 * h);
            let d2 = (c.velocity_mps - a.velocity_mps) / (2.0 * h);
            let d3 = (c.acceleration_mps2 - a.acceleration_mps2) / (2.0 * h);
            assert!((d1 - b.velocity_mps).norm() < 1e-6, "{t}");
            assert!((d2 - b.acceleration_mps2).norm() < 1e-4, "{t}");
            assert!((d3 - b.jerk_mps3).norm() < 1e-2, "{t}");
        }
        // Off: the spec's reference, bit for bit.
        assert_eq!(
            plain.sample(1.0),
            Reference::from_config(&paper_task(Profile::StopAndGo))
                .unwrap()
                .sample(1.0)
        );
        let mut bad = paper_task(Profile::StopAndGo);
        bad.excitation.amplitude_m = 0.001;
        bad.excitation.frequency_hz = 0.0;
        assert!(Reference::from_config(&bad)
            .unwrap_err()
            .to_string()
            .contains("task.excitation.frequency_hz"));
    }

    fn peaks(r: &Reference, dt: f64) -> (f64, f64, f64) {
        let n = (r.duration_s() / dt).ceil() as usize;
        let mut m = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..=n {
            let s = r.sample(k as f64 * dt);
            m.0 = m.0.max(s.velocity_mps.norm());
            m.1 = m.1.max(s.acceleration_mps2.norm());
            m.2 = m.2.max(s.jerk_mps3.norm());
        }
        m
    }

    /// Derivatives agree with central differences of the next-lower one; `tol_jerk` allows for
    /// the jump of the snap at ramp boundaries (stop-and-go).
    fn check_derivatives(r: &Reference, tol_jerk: f64) {
        let h = 1e-6;
        let mut t = 0.0003;
        while t < r.duration_s() + 0.05 {
            let s = r.sample(t);
            let p = r.sample(t + h);
            let m = r.sample(t - h);
            let v = (p.position_m - m.position_m) / (2.0 * h);
            let a = (p.velocity_mps - m.velocity_mps) / (2.0 * h);
            let j = (p.acceleration_mps2 - m.acceleration_mps2) / (2.0 * h);
            assert!(
                (v - s.velocity_mps).norm() < 1e-8,
                "t={t}: v {v} vs {}",
                s.velocity_mps
            );
            assert!(
                (a - s.acceleration_mps2).norm() < 1e-5,
                "t={t}: a {a} vs {}",
                s.acceleration_mps2
            );
            assert!(
                (j - s.jerk_mps3).norm() < tol_jerk,
                "t={t}: j {j} vs {}",
                s.jerk_mps3
            );
            t += 0.000731;
        }
    }

    #[test]
    fn stop_and_go_times_and_peaks_match_spec() {
        let r = Reference::from_config(&paper_task(Profile::StopAndGo)).unwrap();
        assert!((r.duration_s() - 6.2).abs() < 1e-12);
        let expect = [0.5, 1.4, 2.3, 3.2, 4.1, 5.0, 5.9];
        assert_eq!(r.corner_times_s().len(), expect.len());
        for (c, e) in r.corner_times_s().iter().zip(expect) {
            assert!((c - e).abs() < 1e-12, "{c} vs {e}");
        }
        let (v, a, j) = peaks(&r, 1e-5);
        assert!((v - 0.25).abs() < 1e-12, "{v}");
        // 4.6875 = V/Ta·30/16; 144.34 = V/Ta²·10/√3.
        assert!((a - 4.6875).abs() < 1e-6, "{a}");
        assert!((a * 100.0).round() / 100.0 == 4.69);
        assert!((j - 0.25 / 0.01 * 10.0 / 3f64.sqrt()).abs() < 1e-3, "{j}");
        assert_eq!(j.round(), 144.0);
    }

    #[test]
    fn stop_and_go_rests_at_the_vertices() {
        let r = Reference::from_config(&paper_task(Profile::StopAndGo)).unwrap();
        let tri = *r.triangle();
        for (k, &t) in r.corner_times_s().iter().enumerate() {
            let s = r.sample(t);
            assert!(
                (s.position_m - tri.vertex_in_plane(k)).norm() < 1e-15,
                "corner {k}"
            );
            assert!(s.velocity_mps.norm() < 1e-15);
            assert!(s.acceleration_mps2.norm() < 1e-12);
        }
        let s0 = r.sample(-1.0);
        assert_eq!(s0.position_m, tri.vertex_in_plane(0));
        let s_end = r.sample(100.0);
        assert_eq!(s_end.position_m, tri.vertex_in_plane(0));
        assert_eq!(s_end.velocity_mps, Vector2::zeros());
        // Mid-edge: cruising at V towards B.
        let s = r.sample(0.5 + 0.45);
        let dir = (tri.vertex_in_plane(1) - tri.vertex_in_plane(0)).normalize();
        assert!((s.velocity_mps - dir * 0.25).norm() < 1e-15);
        assert!(
            (s.position_m - (tri.vertex_in_plane(0) + tri.vertex_in_plane(1)) * 0.5).norm() < 1e-15
        );
    }

    #[test]
    fn stop_and_go_derivatives_are_consistent() {
        let r = Reference::from_config(&paper_task(Profile::StopAndGo)).unwrap();
        // Snap jumps by up to V/Ta³·60 = 15000 m/s⁴ at ramp ends: central-difference error ≤ h·that/2.
        check_derivatives(&r, 0.02);
    }

    #[test]
    fn rounded_profile_is_smooth_and_returns_to_a() {
        let r = Reference::from_config(&paper_task(Profile::Rounded)).unwrap();
        assert!((r.duration_s() - (0.5 + 6.0 * 0.8 + 0.3)).abs() < 1e-12);
        // Jerk is differentiable away from the knots; its central difference is accurate.
        check_derivatives(&r, 1e-2);
        let tri = *r.triangle();
        let a = tri.vertex_in_plane(0);
        assert_eq!(r.sample(0.5).position_m, a);
        let end = r.sample(r.duration_s());
        assert!((end.position_m - a).norm() < 1e-9, "{}", end.position_m - a);
        assert!(end.velocity_mps.norm() < 1e-8);
        let (v, _, _) = peaks(&r, 1e-4);
        assert!(v <= 0.25 + 1e-12 && v > 0.24, "{v}");
        // Far from the corners it cruises on the edge at V (lagging by 4τ).
        let s = r.sample(0.5 + 0.4 + 0.04);
        let mid = (tri.vertex_in_plane(0) + tri.vertex_in_plane(1)) * 0.5;
        assert!((s.position_m - mid).norm() < 1e-6, "{}", s.position_m - mid);
        assert!((s.velocity_mps.norm() - 0.25).abs() < 1e-6);
    }

    #[test]
    fn sample_at_any_time_is_reproducible() {
        let r = Reference::from_config(&paper_task(Profile::Rounded)).unwrap();
        let a = r.sample(2.345678);
        let _ = r.sample(0.1);
        assert_eq!(a, r.sample(2.345678));
    }

    #[test]
    fn bad_ramps_are_refused_with_the_key() {
        let mut t = paper_task(Profile::StopAndGo);
        t.ramp_time_s = 1.0;
        let e = Reference::from_config(&t).unwrap_err();
        assert!(e.to_string().contains("task.ramp_time_s"), "{e}");
        let mut t = paper_task(Profile::StopAndGo);
        t.speed_mps = f64::NAN;
        let e = Reference::from_config(&t).unwrap_err();
        assert!(e.to_string().contains("task.speed_mps"), "{e}");
    }
}
