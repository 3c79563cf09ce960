//! Test vectors and property tests of the Jacobians (spec kinematics.md §5, §7, §8).

use approx::assert_relative_eq;
use nalgebra::{DMatrix, Isometry3, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use std::f64::consts::{FRAC_PI_2, PI};

use crate::kinematics::arc::CenterOfArc;
use crate::kinematics::arm6::Elbow6;
use crate::kinematics::arm7::Lbr7;
use crate::kinematics::carm::CArm;
use crate::kinematics::dexterity::dexterity;
use crate::kinematics::dh::{DhChain, DhRow, dh_matrix};
use crate::math::rotation::{rot_x, rot_z, vee};

fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

fn e6() -> Elbow6 {
    Elbow6 {
        a2: 400.0,
        d4: 350.0,
        d6: 100.0,
    }
}

fn l7() -> Lbr7 {
    Lbr7 {
        d1: 340.0,
        d3: 400.0,
        d5: 400.0,
        d7: 111.0,
    }
}

fn assert_matrix(j: &DMatrix<f64>, rows: &[&[f64]], tol: f64) {
    for (r, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            assert!(
                (j[(r, c)] - v).abs() <= tol,
                "J[{r},{c}] = {} ≠ {v}",
                j[(r, c)]
            );
        }
    }
}

#[test]
fn tv_k04_one_joint_robot() {
    let c = DhChain::new(vec![DhRow::revolute_deg(0.0, 2.5, 0.0, 0.0)]);
    assert_relative_eq!(
        c.fk(&[0.0]).unwrap().to_homogeneous(),
        Isometry3::translation(2.5, 0.0, 0.0).to_homogeneous(),
        epsilon = 1e-15
    );
    let m = c.fk(&[FRAC_PI_2]).unwrap().to_homogeneous();
    assert_relative_eq!(
        m.fixed_view::<3, 4>(0, 0).into_owned(),
        nalgebra::Matrix3x4::new(0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.5, 0.0, 0.0, 1.0, 0.0),
        epsilon = 1e-15
    );
}

#[test]
fn pt_k01_dh_matrix_is_the_product_of_its_four_motions() {
    let mut r = rng(1);
    for _ in 0..1000 {
        let (al, a, d, th) = (
            r.random_range(-PI..PI),
            r.random_range(-2.0..2.0),
            r.random_range(-2.0..2.0),
            r.random_range(-PI..PI),
        );
        let t = |x: f64, y: f64, z: f64| nalgebra::Matrix4::new_translation(&Vector3::new(x, y, z));
        let prod = t(0.0, 0.0, d)
            * rot_z(th).to_homogeneous()
            * t(a, 0.0, 0.0)
            * rot_x(al).to_homogeneous();
        let m = dh_matrix(al, a, d, th);
        assert_relative_eq!(m, prod, epsilon = 1e-15);
        assert_relative_eq!(
            crate::kinematics::dh::dh_transform(al, a, d, th).to_homogeneous(),
            m,
            epsilon = 1e-15
        );
        let rot = m.fixed_view::<3, 3>(0, 0).into_owned();
        assert_relative_eq!(rot * rot.transpose(), Matrix3::identity(), epsilon = 1e-15);
        assert_relative_eq!(rot.determinant(), 1.0, epsilon = 1e-15);
    }
}

fn q6() -> [f64; 6] {
    [0.3, -0.5, 0.4, 0.2, 0.7, 0.1]
}

#[test]
fn tv_k15_six_joint_jacobian_and_determinant() {
    let j = e6().chain().jacobian(&q6()).unwrap();
    assert_matrix(
        &j,
        &[
            &[
                -121.947103529,
                594.627257462,
                411.422173123,
                -30.824357107,
                72.907650918,
                0.0,
            ],
            &[
                350.913019569,
                183.939765739,
                127.267792040,
                56.554316352,
                38.458441644,
                0.0,
            ],
            &[
                0.0,
                -371.277845340,
                -20.244820584,
                -1.277730929,
                -56.616452590,
                0.0,
            ],
            &[
                0.0,
                -0.295520207,
                -0.295520207,
                -0.095374506,
                -0.478477349,
                0.489394391,
            ],
            &[
                0.0,
                0.955336489,
                0.955336489,
                -0.029502792,
                0.877875871,
                0.285357287,
            ],
            &[1.0, 0.0, 0.0, 0.995004165, -0.019833838, 0.824053608],
        ],
        5e-9,
    );
    let det = DMatrix::from(j.clone()).determinant();
    assert_relative_eq!(det, 26_258_000.555, epsilon = 5e-3);
    assert_relative_eq!(det, det_j6(&q6()), max_relative = 1e-9);
    assert_relative_eq!(dexterity(&j), det.abs(), max_relative = 1e-9);
}

/// `a2 d4 c3 s5 (a2 c2 + d4 s23)` (spec §5.6).
fn det_j6(q: &[f64; 6]) -> f64 {
    let (a2, d4) = (400.0, 350.0);
    a2 * d4 * q[2].cos() * q[4].sin() * (a2 * q[1].cos() + d4 * (q[1] + q[2]).sin())
}

/// The selected expanded entries of App. C as printed (spec §5.6), 1-based (row, col).
fn app_c_entries(q: &[f64; 6]) -> Vec<((usize, usize), f64)> {
    let (a2, d4, d6) = (400.0, 350.0, 100.0);
    let (s1, c1) = q[0].sin_cos();
    let (s2, c2) = q[1].sin_cos();
    let (s3, c3) = q[2].sin_cos();
    let (s4, c4) = q[3].sin_cos();
    let (s5, c5) = q[4].sin_cos();
    let (s23, c23) = (q[1] + q[2]).sin_cos();
    let m11 = d6 * s5 * s1 * c4 * s2 * s3
        - d6 * s5 * s1 * c4 * c2 * c3
        - d6 * s5 * c1 * s4
        - d6 * s1 * c5 * c2 * s3
        - d6 * s1 * c5 * s2 * c3
        - s1 * d4 * c2 * s3
        - s1 * d4 * s2 * c3
        - s1 * c2 * a2;
    let inner = d6 * c4 * s5 * c2 * s3 + d6 * c4 * s5 * s2 * c3 + d6 * c5 * s2 * s3
        - d6 * c5 * c2 * c3
        + d4 * s2 * s3
        - d4 * c2 * c3;
    let m12 = -c1 * (inner + s2 * a2);
    let m13 = -c1 * inner;
    let m14 = s5 * (c1 * s4 * s2 * s3 - c1 * s4 * c2 * c3 - s1 * c4) * d6;
    let m15 = -d6
        * (c5 * c1 * c4 * s2 * s3 - c5 * c1 * c4 * c2 * c3
            + c5 * s1 * s4
            + c1 * s5 * c2 * s3
            + c1 * s5 * s2 * c3);
    let m33 = d6 * s5 * c4 * s2 * s3
        - d6 * s5 * c4 * c2 * c3
        - d6 * c5 * c2 * s3
        - d6 * c5 * s2 * c3
        - d4 * c2 * s3
        - d4 * s2 * c3;
    let m32 = m33 - c2 * a2;
    let m34 = s5 * s4 * (c2 * s3 + s2 * c3) * d6;
    let m35 = d6 * (-c4 * c5 * c2 * s3 - c4 * c5 * s2 * c3 + s5 * s2 * s3 - s5 * c2 * c3);
    let z5 = [
        c1 * (c23 * c4 * s5 + s23 * c5) - s1 * s4 * s5,
        s1 * (c23 * c4 * s5 + s23 * c5) + c1 * s4 * s5,
        -c4 * s5 * s23 + c5 * c23,
    ];
    let mut v = vec![
        ((1, 1), m11),
        ((1, 2), m12),
        ((1, 3), m13),
        ((1, 4), m14),
        ((1, 5), m15),
        ((3, 2), m32),
        ((3, 3), m33),
        ((3, 4), m34),
        ((3, 5), m35),
        ((1, 6), 0.0),
        ((2, 6), 0.0),
        ((3, 6), 0.0),
        ((3, 1), 0.0),
    ];
    let w4 = [
        0.0,
        -s1,
        -s1,
        c1 * s23,
        c1 * s4 * s2 * s3 - c1 * s4 * c2 * c3 - s1 * c4,
        z5[0],
    ];
    let w5 = [
        0.0,
        c1,
        c1,
        s1 * s23,
        s1 * s4 * s2 * s3 - s1 * s4 * c2 * c3 + c1 * c4,
        z5[1],
    ];
    let w6 = [1.0, 0.0, 0.0, c23, s23 * s4, z5[2]];
    for (row, vals) in [(4, w4), (5, w5), (6, w6)] {
        for (c, x) in vals.iter().enumerate() {
            v.push(((row, c + 1), *x));
        }
    }
    v
}

#[test]
fn tv_k16_app_c_closed_forms_equal_the_generic_jacobian() {
    let j = e6().chain().jacobian(&q6()).unwrap();
    for ((r, c), v) in app_c_entries(&q6()) {
        assert!(
            (j[(r - 1, c - 1)] - v).abs() < 1e-9,
            "m{r}{c}: {} vs {v}",
            j[(r - 1, c - 1)]
        );
    }
}

#[test]
fn tv_k16b_six_joint_cross_check_in_metres() {
    let r = Elbow6 {
        a2: 0.4,
        d4: 0.4,
        d6: 0.074,
    };
    let q = [10.0, -30.0, 45.0, 20.0, 60.0, 0.0].map(f64::to_radians);
    assert_relative_eq!(
        r.fk(&q).translation.vector,
        Vector3::new(0.50601223, 0.1114804, 0.60652324),
        epsilon = 5e-8
    );
}

fn q7() -> [f64; 7] {
    [0.3, -0.5, 0.4, 0.9, 0.2, 0.7, 0.1]
}

#[test]
fn tv_k20_seven_joint_jacobian_and_manipulability() {
    let j = l7().chain().jacobian(&q7()).unwrap();
    assert_matrix(
        &j,
        &[
            &[
                -178.119064148,
                718.112804412,
                -262.812969169,
                355.915258662,
                -52.856717929,
                37.29191188,
                0.0,
            ],
            &[
                -26.394478581,
                222.138321713,
                321.118283901,
                210.584781147,
                47.618152955,
                26.047160129,
                0.0,
            ],
            &[
                0.0,
                -27.422174148,
                -85.320363414,
                -262.708090449,
                -7.217776323,
                -101.25146299,
                0.0,
            ],
            &[
                0.0,
                -0.295520207,
                -0.458012711,
                -0.598675272,
                0.230037838,
                -0.739170404,
                0.583742976,
            ],
            &[
                0.0,
                0.955336489,
                -0.141679934,
                0.778930107,
                0.390462105,
                0.665912125,
                0.708163928,
            ],
            &[
                1.0,
                0.0,
                0.877582562,
                -0.186697099,
                0.891415693,
                -0.100936397,
                0.39717501,
            ],
        ],
        5e-9,
    );
    // det(JᵀJ) of the 6×7 Jacobian is zero up to round-off; √det(JJᵀ) is the measure (K-A22).
    let jtj = (j.transpose() * &j).determinant();
    assert!(jtj.abs() < 1e5, "{jtj}");
    assert_relative_eq!(dexterity(&j), 49_715_132.78, max_relative = 1e-9);
}

/// App. D expanded entries as printed (spec §5.7).
fn app_d_entries(q: &[f64; 7]) -> Vec<((usize, usize), f64)> {
    let (d3, d5, d7) = (400.0, 400.0, 111.0);
    let (s1, c1) = q[0].sin_cos();
    let (s2, c2) = q[1].sin_cos();
    let (s3, c3) = q[2].sin_cos();
    let (s4, c4) = q[3].sin_cos();
    let (s5, c5) = q[4].sin_cos();
    let (s6, c6) = q[5].sin_cos();
    let m12 = -c1
        * (d7 * s6 * c5 * s2 * c3 * c4 + d7 * s6 * c5 * c2 * s4 - d7 * s6 * s2 * s3 * s5
            + d7 * c6 * s2 * c3 * s4
            - d7 * c6 * c2 * c4
            + d5 * s2 * c3 * s4
            - d5 * c2 * c4
            - c2 * d3);
    let m33 = s2 * (d7 * s6 * c5 * c4 * s3 + d7 * s6 * s5 * c3 + d7 * c6 * s4 * s3 + d5 * s4 * s3);
    let m35 = s6 * (s5 * s2 * c3 * c4 + s5 * c2 * s4 + s2 * s3 * c5) * d7;
    let m15 = -s6
        * (c5 * c1 * c2 * s3 - s5 * c1 * s2 * s4 - s5 * c4 * s1 * s3
            + c5 * s1 * c3
            + s5 * c4 * c1 * c2 * c3)
        * d7;
    let z4 = [
        s4 * (c1 * c2 * c3 - s1 * s3) + c1 * s2 * c4,
        s4 * (s1 * c2 * c3 + c1 * s3) + s1 * s2 * c4,
        -s2 * c3 * s4 + c2 * c4,
    ];
    let z5 = [
        -s5 * c4 * c1 * c2 * c3 + s5 * c4 * s1 * s3 + s5 * c1 * s2 * s4
            - c5 * c1 * c2 * s3
            - c5 * s1 * c3,
        -s5 * c4 * s1 * c2 * c3 - s5 * c4 * c1 * s3 + s5 * s1 * s2 * s4 - c5 * s1 * c2 * s3
            + c5 * c1 * c3,
        s5 * s2 * c3 * c4 + s5 * c2 * s4 + s2 * s3 * c5,
    ];
    let a = l7().fk(q).rotation * Vector3::z();
    let mut v = vec![
        ((1, 2), m12),
        ((3, 3), m33),
        ((3, 5), m35),
        ((1, 5), m15),
        ((1, 7), 0.0),
        ((2, 7), 0.0),
        ((3, 7), 0.0),
        ((3, 1), 0.0),
    ];
    let w4 = [
        0.0,
        -s1,
        c1 * s2,
        -c1 * c2 * s3 - s1 * c3,
        z4[0],
        z5[0],
        a.x,
    ];
    let w5 = [0.0, c1, s1 * s2, -s1 * c2 * s3 + c1 * c3, z4[1], z5[1], a.y];
    let w6 = [1.0, 0.0, c2, s2 * s3, z4[2], z5[2], a.z];
    for (row, vals) in [(4, w4), (5, w5), (6, w6)] {
        for (c, x) in vals.iter().enumerate() {
            v.push(((row, c + 1), *x));
        }
    }
    v
}

#[test]
fn pt_k07_generic_jacobian_equals_app_c_and_app_d_at_random_q() {
    let mut r = rng(7);
    for _ in 0..1000 {
        let q: [f64; 6] = std::array::from_fn(|_| r.random_range(-PI..PI));
        let j = e6().chain().jacobian(&q).unwrap();
        for ((row, c), v) in app_c_entries(&q) {
            assert!(
                (j[(row - 1, c - 1)] - v).abs() <= 1e-12 * v.abs().max(850.0),
                "App. C m{row}{c}"
            );
        }
        let q: [f64; 7] = std::array::from_fn(|_| r.random_range(-PI..PI));
        let j = l7().chain().jacobian(&q).unwrap();
        for ((row, c), v) in app_d_entries(&q) {
            assert!(
                (j[(row - 1, c - 1)] - v).abs() <= 1e-12 * v.abs().max(1251.0),
                "App. D m{row}{c}"
            );
        }
    }
}

#[test]
fn tv_k21_seven_joint_cross_check_in_metres() {
    let q = [0.0, 30.0, 0.0, -60.0, 0.0, 45.0, 0.0].map(f64::to_radians);
    assert_relative_eq!(
        Lbr7::TABLE_3_3_M.fk(&q).translation.vector,
        Vector3::new(0.0287289140, 0.0, 1.14003809),
        epsilon = 5e-9
    );
}

#[test]
fn tv_k37_pt_k09_six_joint_determinant_formula() {
    let mut r = rng(37);
    for _ in 0..1000 {
        let q: [f64; 6] = std::array::from_fn(|_| r.random_range(-PI..PI));
        let det = e6().chain().jacobian(&q).unwrap().determinant();
        assert_relative_eq!(det, det_j6(&q), max_relative = 1e-9, epsilon = 1e-3);
    }
    // Zero on each singular set: c3 = 0, s5 = 0, a2 c2 + d4 s23 = 0.
    for q in [
        [0.2, -0.4, FRAC_PI_2, 0.3, 0.5, 0.1],
        [0.2, -0.4, 0.7, 0.3, 0.0, 0.1],
    ] {
        assert!(e6().chain().jacobian(&q).unwrap().determinant().abs() < 1e-6);
    }
    // a2 c2 + d4 s23 = 0: choose θ2, then θ3 with sin(θ2 + θ3) = −a2 c2 / d4.
    let t2: f64 = 1.2;
    let t3 = (-400.0 * t2.cos() / 350.0).asin() - t2;
    assert!(
        e6().chain()
            .jacobian(&[0.1, t2, t3, 0.4, 0.6, 0.2])
            .unwrap()
            .determinant()
            .abs()
            < 1e-6
    );
}

#[test]
fn tv_k26_example_4_5_ct_submodel_jacobian() {
    let (a4, a5) = (200.0, 150.0);
    let c = DhChain::new(vec![
        DhRow::prismatic_deg(-90.0, 0.0, 0.0, 0.0),
        DhRow::prismatic_deg(90.0, a4, 0.0, -90.0),
        DhRow::revolute_deg(90.0, a5, 0.0, 90.0),
    ]);
    let j = c.jacobian(&[100.0, 400.0, 0.7]).unwrap();
    assert_matrix(
        &j,
        &[
            &[0.0, 0.0, 0.0],
            &[0.0, 1.0, -96.6326530857],
            &[1.0, 0.0, -114.7263280927],
            &[0.0, 0.0, -1.0],
            &[0.0, 0.0, 0.0],
            &[0.0, 0.0, 0.0],
        ],
        1e-9,
    );
    // The same beam centre as the full C-arm at θ2 = θ4 = 0.
    let full = CArm { a4, a5 }.beam(&[100.0, 0.0, 400.0, 0.0, 0.7]).center;
    assert_relative_eq!(
        c.fk(&[100.0, 400.0, 0.7]).unwrap().translation.vector,
        full,
        epsilon = 1e-9
    );
}

#[test]
fn tv_k27_ex_4_7_full_carm_jacobian_and_pt_k13_ct_motion() {
    let carm = CArm {
        a4: 200.0,
        a5: 150.0,
    };
    let j = carm
        .chain()
        .jacobian(&[100.0, 0.0, 400.0, 0.4, 0.7])
        .unwrap();
    assert_matrix(
        &j,
        &[
            &[0.0, -514.7263280927, 0.0, 95.2076312964, -44.676536505],
            &[0.0, 40.2531408842, 1.0, 0.0, -96.6326530857],
            &[1.0, 0.0, 0.0, -40.2531408842, -105.6699457913],
            &[0.0, 0.0, 0.0, 0.0, -0.921060994],
            &[0.0, 0.0, 0.0, 1.0, 0.0],
            &[0.0, 1.0, 0.0, 0.0, 0.3894183423],
        ],
        1e-9,
    );
    let (a5, alpha) = (150.0, 0.4f64);
    for k in 0..36 {
        let t = k as f64 * 10f64.to_radians();
        // Vertical C: J_v·(ḋ1, ḋ3, θ̇5 = 1) = 0 with eq. 4.3.
        let (d1, d3) = carm.ct_compensation(t, 0.0, 500.0, 300.0);
        let jv = carm.chain().jacobian(&[d1, 0.0, d3, 0.0, t]).unwrap();
        let rates = [a5 * t.cos(), 0.0, a5 * t.sin(), 0.0, 1.0];
        for r in 0..3 {
            let v: f64 = (0..5).map(|c| jv[(r, c)] * rates[c]).sum();
            assert!(v.abs() < 1e-9, "row {r}: {v}");
        }
        // Tilted C: y and z rates vanish, x is −a5 sα cos t (K-A24).
        let (d1, d3) = carm.ct_compensation(t, alpha, 500.0, 300.0);
        let jv = carm.chain().jacobian(&[d1, 0.0, d3, alpha, t]).unwrap();
        let rates = [a5 * alpha.cos() * t.cos(), 0.0, a5 * t.sin(), 0.0, 1.0];
        let v: Vec<f64> = (0..3)
            .map(|r| (0..5).map(|c| jv[(r, c)] * rates[c]).sum())
            .collect();
        assert!(v[1].abs() < 1e-9 && v[2].abs() < 1e-9);
        assert_relative_eq!(v[0], -a5 * alpha.sin() * t.cos(), epsilon = 1e-9);
    }
}

/// Central finite-difference Jacobian of a chain (J_v of the tool origin, J_ω by vee).
fn fd_jacobian(c: &DhChain, q: &[f64], h: f64) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(6, q.len());
    let r0 = c.fk(q).unwrap().rotation.to_rotation_matrix().into_inner();
    for k in 0..q.len() {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[k] += h;
        qm[k] -= h;
        let (fp, fm) = (c.fk(&qp).unwrap(), c.fk(&qm).unwrap());
        let dv = (fp.translation.vector - fm.translation.vector) / (2.0 * h);
        let dr = (fp.rotation.to_rotation_matrix().into_inner()
            - fm.rotation.to_rotation_matrix().into_inner())
            / (2.0 * h);
        let w = vee(&(dr * r0.transpose()));
        for r in 0..3 {
            j[(r, k)] = dv[r];
            j[(r + 3, k)] = w[r];
        }
    }
    j
}

#[test]
fn pt_k06_jacobians_match_finite_differences_on_every_device() {
    let mut r = rng(6);
    let mut tool_e6 = e6().chain();
    tool_e6.tool = crate::math::pose_from_xyz_rpy([10.0, -20.0, 50.0], [0.1, 0.2, 0.3]);
    let devices: Vec<(DhChain, f64)> = vec![
        (e6().chain(), 1000.0),
        (tool_e6, 1000.0),
        (l7().chain(), 1300.0),
        (
            CArm {
                a4: 200.0,
                a5: 150.0,
            }
            .chain(),
            1000.0,
        ),
        (CenterOfArc { r_arc: 160.0 }.chain(), 200.0),
    ];
    for (c, scale) in devices {
        for _ in 0..1000 {
            let q: Vec<f64> = (0..c.dof()).map(|_| r.random_range(-PI..PI)).collect();
            let j = c.jacobian(&q).unwrap();
            let fd = fd_jacobian(&c, &q, 1e-6);
            for k in 0..q.len() {
                for row in 0..6 {
                    let s = if row < 3 { scale } else { 1.0 };
                    assert!(
                        (j[(row, k)] - fd[(row, k)]).abs() <= 1e-6 * s,
                        "J[{row},{k}] {} vs {}",
                        j[(row, k)],
                        fd[(row, k)]
                    );
                }
            }
        }
    }
}

#[test]
fn pt_k08_componentwise_jacobian_and_tool_shift() {
    let mut r = rng(8);
    let c = e6().chain();
    for _ in 0..200 {
        let q: [f64; 6] = std::array::from_fn(|_| r.random_range(-PI..PI));
        let ja = c.componentwise_jacobian(&q).unwrap();
        let h = 1e-6;
        for k in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            let (mp, mm) = (
                c.fk(&qp).unwrap().to_homogeneous(),
                c.fk(&qm).unwrap().to_homogeneous(),
            );
            for col in 0..4 {
                for row in 0..3 {
                    let fd = (mp[(row, col)] - mm[(row, col)]) / (2.0 * h);
                    let s = if col == 3 { 1000.0 } else { 1.0 };
                    assert!((ja[(3 * col + row, k)] - fd).abs() <= 1e-6 * s);
                }
            }
        }
        // v_tcp = v + ω × r for a tool offset r (expressed in the world).
        let mut with_tool = c.clone();
        with_tool.tool = Isometry3::translation(0.0, 30.0, 80.0);
        let (j0, jt) = (c.jacobian(&q).unwrap(), with_tool.jacobian(&q).unwrap());
        let rr = c.fk(&q).unwrap().rotation * Vector3::new(0.0, 30.0, 80.0);
        for k in 0..6 {
            let v = Vector3::new(j0[(0, k)], j0[(1, k)], j0[(2, k)]);
            let w = Vector3::new(j0[(3, k)], j0[(4, k)], j0[(5, k)]);
            let vt = Vector3::new(jt[(0, k)], jt[(1, k)], jt[(2, k)]);
            assert_relative_eq!(vt, v + w.cross(&rr), epsilon = 1e-9);
        }
    }
}

#[test]
fn pt_k15_two_link_straight_line_by_integrating_eq_4_34() {
    let (l1, l2) = (0.7, 0.5);
    let rate = |t: &[f64; 2]| {
        let (c1, c12, s2) = (t[0].cos(), (t[0] + t[1]).cos(), t[1].sin());
        [c12 / (l1 * s2), -c1 / (l2 * s2) - c12 / (l1 * s2)]
    };
    let tip = |t: &[f64; 2]| {
        (
            l1 * t[0].cos() + l2 * (t[0] + t[1]).cos(),
            l1 * t[0].sin() + l2 * (t[0] + t[1]).sin(),
        )
    };
    let mut th = [0.4, 1.1];
    let (x0, y0) = tip(&th);
    let dt = 1e-4;
    for _ in 0..2000 {
        let add = |a: &[f64; 2], k: &[f64; 2], s: f64| [a[0] + s * k[0], a[1] + s * k[1]];
        let k1 = rate(&th);
        let k2 = rate(&add(&th, &k1, dt / 2.0));
        let k3 = rate(&add(&th, &k2, dt / 2.0));
        let k4 = rate(&add(&th, &k3, dt));
        for i in 0..2 {
            th[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    let (x, y) = tip(&th);
    assert!((y - y0).abs() < 1e-9, "y drifted by {}", y - y0);
    assert_relative_eq!(x - x0, 0.2, epsilon = 1e-9);
}

#[test]
fn pt_k18_frames_are_right_handed_and_dh_x_is_normal_to_the_previous_z() {
    let mut r = rng(18);
    for c in [
        e6().chain(),
        l7().chain(),
        CArm {
            a4: 200.0,
            a5: 150.0,
        }
        .chain(),
        CenterOfArc { r_arc: 160.0 }.chain(),
    ] {
        for _ in 0..100 {
            let q: Vec<f64> = (0..c.dof()).map(|_| r.random_range(-PI..PI)).collect();
            let f = c.frames(&q).unwrap();
            for i in 1..f.len() {
                let rot = f[i].rotation.to_rotation_matrix().into_inner();
                assert_relative_eq!(rot.determinant(), 1.0, epsilon = 1e-12);
                let z_prev = f[i - 1].rotation * Vector3::z();
                let x_i = f[i].rotation * Vector3::x();
                assert!(z_prev.dot(&x_i).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn pt_k17_cubic_boundary_conditions() {
    use crate::kinematics::cubic_coefficients;
    let mut r = rng(17);
    for _ in 0..1000 {
        let (a, b, u, v, tf) = (
            r.random_range(-3.0..3.0),
            r.random_range(-3.0..3.0),
            r.random_range(-2.0..2.0),
            r.random_range(-2.0..2.0),
            r.random_range(0.1..5.0),
        );
        let [c0, c1, c2, c3] = cubic_coefficients(a, b, u, v, tf);
        let p = |t: f64| c0 + t * (c1 + t * (c2 + t * c3));
        let dp = |t: f64| c1 + t * (2.0 * c2 + 3.0 * t * c3);
        let tol = 1e-12 * (1.0 + (b - a).abs() / tf.powi(2) * 10.0);
        assert!((p(0.0) - a).abs() < 1e-15 && (dp(0.0) - u).abs() < 1e-15);
        assert!((p(tf) - b).abs() < tol * 10.0, "{} vs {b}", p(tf));
        assert!((dp(tf) - v).abs() < tol * 10.0, "{} vs {v}", dp(tf));
    }
}

#[test]
fn pt_k14_incremental_ik_converges_to_the_nearest_analytic_solution() {
    use crate::kinematics::arm6::Prefs6;
    let robot = e6();
    let c = robot.chain();
    let mut r = rng(14);
    for _ in 0..100 {
        let q0: [f64; 6] = std::array::from_fn(|_| r.random_range(-2.5..2.5));
        if q0[4].sin().abs() < 0.2 || q0[2].cos().abs() < 0.2 {
            continue;
        }
        // A small move: the goal is the FK of a nearby configuration.
        let q1: [f64; 6] = std::array::from_fn(|i| q0[i] + r.random_range(-0.1..0.1));
        let goal = robot.fk(&q1);
        let q = c.ik_incremental(&q0, &goal, 100, 1e-9).unwrap();
        let reached = c.fk(&q).unwrap();
        assert!((reached.translation.vector - goal.translation.vector).norm() < 1e-9);
        assert!(reached.rotation.angle_to(&goal.rotation) < 1e-12);
        let sols = robot.ik_all(&goal, Prefs6::default());
        let qa: [f64; 6] = std::array::from_fn(|i| q[i]);
        let nearest = crate::kinematics::ik::nearest_within_limits(
            sols.iter().map(|(_, s)| s),
            &qa,
            &[(-10.0, 10.0); 6],
        )
        .unwrap();
        for (a, b) in nearest.iter().zip(&qa) {
            assert!(crate::math::wrap_angle(a - b).abs() < 1e-7);
        }
    }
}

#[test]
fn pt_k20_limits_are_respected_or_reported() {
    use crate::kinematics::arm6::Prefs6;
    use crate::kinematics::ik::{IkError, nearest_within_limits, within_limits};
    let robot = e6();
    let mut r = rng(20);
    let limits = [
        (-2.9, 2.9),
        (-2.0, 2.0),
        (-2.6, 2.6),
        (-3.1, 3.1),
        (-2.1, 2.1),
        (-3.1, 3.1),
    ];
    for _ in 0..1000 {
        let q: [f64; 6] = std::array::from_fn(|_| r.random_range(-PI..PI));
        let sols = robot.ik_all(&robot.fk(&q), Prefs6::default());
        match nearest_within_limits(sols.iter().map(|(_, s)| s), &q, &limits) {
            Ok(s) => assert!(within_limits(&s, &limits)),
            Err(e) => {
                assert_eq!(e, IkError::OutsideLimits);
                assert!(sols.iter().all(|(_, s)| !within_limits(s, &limits)));
            }
        }
    }
}

#[test]
fn pt_k16_dexterity_ordering_wider_ranges_beat_an_extra_joint() {
    // Book Example 3.2, spec §6.3 set-up at reduced sampling (fast): a slice y = 0 of points,
    // 40 directions, Δ every 15° for the seven-joint arm. (a) six-joint version (Δ = 0, θ3 = 0)
    // with P joints ±120°; (b) seven joints, ±120°; (c) six-joint version with P joints ±150°.
    use crate::kinematics::dexterity::{fibonacci_directions, reachable_fraction_lbr7};
    let robot = l7();
    let dirs = fibonacci_directions(40);
    let r = 170f64.to_radians();
    let lim = |p: f64| {
        [
            (-r, r),
            (-p, p),
            (-r, r),
            (-p, p),
            (-r, r),
            (-p, p),
            (-r, r),
        ]
    };
    let locked = |p: f64| {
        let mut l = lim(p);
        l[2] = (-1e-9, 1e-9);
        l
    };
    let deltas: Vec<f64> = (0..24).map(|k| -PI + k as f64 * PI / 12.0).collect();
    let mut f = [0.0; 3];
    let mut n = 0;
    for xi in 0..7 {
        for zi in 0..11 {
            let p = Vector3::new(100.0 + 200.0 * xi as f64, 0.0, -600.0 + 250.0 * zi as f64);
            f[0] +=
                reachable_fraction_lbr7(&robot, &p, &dirs, &[0.0], &locked(120f64.to_radians()));
            f[1] += reachable_fraction_lbr7(&robot, &p, &dirs, &deltas, &lim(120f64.to_radians()));
            f[2] +=
                reachable_fraction_lbr7(&robot, &p, &dirs, &[0.0], &locked(150f64.to_radians()));
            n += 1;
        }
    }
    let mean = f.map(|v| v / n as f64);
    assert!(
        mean[0] < mean[1] && mean[1] < mean[2],
        "mean reachable fractions (a, b, c) = {mean:?}"
    );
    assert!(mean[0] > 0.05, "{mean:?}");
}
