//! Franka Panda kinematics: the modified (Craig) Denavit–Hartenberg table, forward kinematics of the
//! grasp-target frame, its geometric Jacobian and a damped-least-squares inverse kinematics.
//!
//! Everything here is plain `f64` code on fixed-size arrays: the IK system is 6 × 7, so a
//! hand-written 6 × 6 Cholesky solve is both the simplest and the fastest option.

// Index loops read like the matrix formulas they implement.
#![allow(clippy::needless_range_loop)]

/// Number of arm joints.
pub const ARM_DOF: usize = 7;

/// One row of the modified DH table: `T = RotX(alpha) · TransX(a) · RotZ(theta) · TransZ(d)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Link length `a` along the previous x axis (m).
    pub a: f64,
    /// Link offset `d` along the new z axis (m).
    pub d: f64,
    /// Link twist `alpha` about the previous x axis (rad).
    pub alpha: f64,
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// The Franka Panda's modified DH table (public Franka documentation), joints 1 to 7.
pub const DH: [DhRow; ARM_DOF] = [
    DhRow {
        a: 0.0,
        d: 0.333,
        alpha: 0.0,
    },
    DhRow {
        a: 0.0,
        d: 0.0,
        alpha: -HALF_PI,
    },
    DhRow {
        a: 0.0,
        d: 0.316,
        alpha: HALF_PI,
    },
    DhRow {
        a: 0.0825,
        d: 0.0,
        alpha: HALF_PI,
    },
    DhRow {
        a: -0.0825,
        d: 0.384,
        alpha: -HALF_PI,
    },
    DhRow {
        a: 0.0,
        d: 0.0,
        alpha: HALF_PI,
    },
    DhRow {
        a: 0.088,
        d: 0.0,
        alpha: HALF_PI,
    },
];

/// Distance from joint 7's frame to the flange along its z axis (m).
pub const FLANGE_D: f64 = 0.107;
/// Rotation of the hand about the flange's z axis (rad).
pub const HAND_YAW: f64 = -std::f64::consts::FRAC_PI_4;
/// Distance from the hand frame to the grasp target (tool centre point) along its z axis (m).
pub const TCP_D: f64 = 0.1034;

/// Lower joint limits (rad), joints 1 to 7.
pub const Q_MIN: [f64; ARM_DOF] = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
/// Upper joint limits (rad), joints 1 to 7.
pub const Q_MAX: [f64; ARM_DOF] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// panda-gym's neutral joint configuration (rad).
pub const Q_NEUTRAL: [f64; ARM_DOF] = [0.00, 0.41, 0.00, -1.85, 0.00, 2.26, 0.79];

/// A rigid transform: rotation matrix (row-major, `r[row][col]`) and translation (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation matrix; its columns are the frame's axes in the parent frame.
    pub r: [[f64; 3]; 3],
    /// Origin of the frame in the parent frame (m).
    pub p: [f64; 3],
}

impl Frame {
    /// The identity transform.
    pub const IDENTITY: Frame = Frame {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        p: [0.0; 3],
    };

    /// A pure translation.
    pub fn translation(p: [f64; 3]) -> Frame {
        Frame {
            p,
            ..Frame::IDENTITY
        }
    }

    /// A rotation by `angle` about the z axis.
    pub fn rot_z(angle: f64) -> Frame {
        let (s, c) = angle.sin_cos();
        Frame {
            r: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            p: [0.0; 3],
        }
    }

    /// A rotation by `angle` about the x axis.
    pub fn rot_x(angle: f64) -> Frame {
        let (s, c) = angle.sin_cos();
        Frame {
            r: [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
            p: [0.0; 3],
        }
    }

    /// The transform of one modified-DH row at joint angle `theta`.
    pub fn dh(row: &DhRow, theta: f64) -> Frame {
        let (sa, ca) = row.alpha.sin_cos();
        let (st, ct) = theta.sin_cos();
        // RotX(alpha) · RotZ(theta)
        let r = [
            [ct, -st, 0.0],
            [ca * st, ca * ct, -sa],
            [sa * st, sa * ct, ca],
        ];
        // (a, 0, 0) + RotX(alpha) · (0, 0, d)
        let p = [row.a, -sa * row.d, ca * row.d];
        Frame { r, p }
    }

    /// Composition `self · other` (apply `other` first, in `self`'s frame).
    pub fn mul(&self, other: &Frame) -> Frame {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.r[i][k] * other.r[k][j]).sum();
            }
        }
        let p = self.transform_point(other.p);
        Frame { r, p }
    }

    /// Maps a point from this frame to the parent frame.
    pub fn transform_point(&self, q: [f64; 3]) -> [f64; 3] {
        let mut out = self.p;
        for (i, o) in out.iter_mut().enumerate() {
            *o += self.r[i][0] * q[0] + self.r[i][1] * q[1] + self.r[i][2] * q[2];
        }
        out
    }

    /// Column `j` of the rotation (the frame's `j`-th axis in the parent frame).
    pub fn axis(&self, j: usize) -> [f64; 3] {
        [self.r[0][j], self.r[1][j], self.r[2][j]]
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The Panda's kinematic model, placed at a base pose in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PandaKinematics {
    /// Pose of the robot base (joint 1's base frame) in the world.
    pub base: Frame,
}

/// The frames of one forward-kinematics pass, all in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkFrames {
    /// Frames 1 to 7 of the DH chain (joint `i` rotates about the z axis of `links[i]`).
    pub links: [Frame; ARM_DOF],
    /// The grasp-target (tool centre point) frame.
    pub tcp: Frame,
}

/// Parameters of the damped-least-squares IK.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkParams {
    /// Maximum number of Gauss–Newton iterations.
    pub max_iters: usize,
    /// Damping `lambda` of `J^T (J J^T + lambda^2 I)^-1` (m).
    pub damping: f64,
    /// Stop when the squared task error falls below this (m^2, rad^2).
    pub tolerance_sq: f64,
    /// Weight of the rotation error against the position error (m / rad).
    pub rotation_weight: f64,
    /// Gain of a null-space pull towards the neutral pose, applied in the first iteration of each
    /// solve (0 disables it); the later iterations remove the task error it leaves.
    pub null_gain: f64,
    /// Margin (rad) kept from each joint limit by the IK solution, so that the joint servos never
    /// drive a joint into its limit stop.
    pub limit_margin: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        IkParams {
            max_iters: 20,
            damping: 0.02,
            tolerance_sq: 1e-10,
            rotation_weight: 0.5,
            null_gain: 0.5,
            limit_margin: 0.02,
        }
    }
}

impl PandaKinematics {
    /// A Panda whose base frame sits at `base_position` (m) with the world's orientation.
    pub fn at(base_position: [f64; 3]) -> Self {
        PandaKinematics {
            base: Frame::translation(base_position),
        }
    }

    /// The flange-to-grasp-target transform.
    pub fn flange_to_tcp() -> Frame {
        Frame::translation([0.0, 0.0, FLANGE_D])
            .mul(&Frame::rot_z(HAND_YAW))
            .mul(&Frame::translation([0.0, 0.0, TCP_D]))
    }

    /// Forward kinematics of every link frame and of the grasp target.
    pub fn forward(&self, q: &[f64; ARM_DOF]) -> FkFrames {
        let mut links = [Frame::IDENTITY; ARM_DOF];
        let mut t = self.base;
        for i in 0..ARM_DOF {
            t = t.mul(&Frame::dh(&DH[i], q[i]));
            links[i] = t;
        }
        let tcp = t.mul(&Self::flange_to_tcp());
        FkFrames { links, tcp }
    }

    /// Geometric Jacobian (rows: linear x, y, z then angular x, y, z) of the grasp target.
    pub fn jacobian(fk: &FkFrames) -> [[f64; ARM_DOF]; 6] {
        let mut j = [[0.0; ARM_DOF]; 6];
        for i in 0..ARM_DOF {
            let z = fk.links[i].axis(2);
            let lin = cross(z, sub(fk.tcp.p, fk.links[i].p));
            for k in 0..3 {
                j[k][i] = lin[k];
                j[k + 3][i] = z[k];
            }
        }
        j
    }

    /// Joint angles that put the grasp target at `target` (m, world) with orientation `target_rot`
    /// (rotation matrix, world), starting the search from `q0`. The result respects the joint
    /// limits; when the target is out of reach it is the damped least-squares compromise.
    pub fn inverse(
        &self,
        q0: &[f64; ARM_DOF],
        target: [f64; 3],
        target_rot: &[[f64; 3]; 3],
        params: &IkParams,
    ) -> [f64; ARM_DOF] {
        let m = params.limit_margin.max(0.0);
        let lo: [f64; ARM_DOF] = std::array::from_fn(|i| Q_MIN[i] + m);
        let hi: [f64; ARM_DOF] = std::array::from_fn(|i| (Q_MAX[i] - m).max(lo[i]));
        let mut q = *q0;
        for i in 0..ARM_DOF {
            q[i] = q[i].clamp(lo[i], hi[i]);
        }
        let w = params.rotation_weight;
        for iter in 0..params.max_iters {
            let fk = self.forward(&q);
            let ep = sub(target, fk.tcp.p);
            // Orientation error 0.5 Σ_k r_k × r_k^target (small-angle axis-angle).
            let mut er = [0.0; 3];
            for k in 0..3 {
                let c = cross(
                    fk.tcp.axis(k),
                    [target_rot[0][k], target_rot[1][k], target_rot[2][k]],
                );
                for m in 0..3 {
                    er[m] += 0.5 * c[m];
                }
            }
            let e = [ep[0], ep[1], ep[2], w * er[0], w * er[1], w * er[2]];
            let err_sq: f64 = e.iter().map(|v| v * v).sum();
            if err_sq < params.tolerance_sq && iter > 0 {
                break;
            }
            let mut jac = Self::jacobian(&fk);
            for row in jac.iter_mut().skip(3) {
                for v in row.iter_mut() {
                    *v *= w;
                }
            }
            let mut dq = dls_step(&jac, &e, params.damping);
            if params.null_gain > 0.0 && iter == 0 {
                let mut z = [0.0; ARM_DOF];
                for i in 0..ARM_DOF {
                    z[i] = params.null_gain * (Q_NEUTRAL[i] - q[i]);
                }
                // Project z onto the (damped) null space: z - J^+ J z.
                let mut jz = [0.0; 6];
                for (r, row) in jac.iter().enumerate() {
                    jz[r] = row.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
                }
                let back = dls_step(&jac, &jz, params.damping);
                for i in 0..ARM_DOF {
                    dq[i] += z[i] - back[i];
                }
            }
            for i in 0..ARM_DOF {
                q[i] = (q[i] + dq[i]).clamp(lo[i], hi[i]);
            }
        }
        q
    }
}

/// `J^T (J J^T + lambda^2 I)^-1 e` for a 6 × 7 Jacobian.
fn dls_step(jac: &[[f64; ARM_DOF]; 6], e: &[f64; 6], lambda: f64) -> [f64; ARM_DOF] {
    let mut a = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..=r {
            let v: f64 = (0..ARM_DOF).map(|k| jac[r][k] * jac[c][k]).sum();
            a[r][c] = v;
            a[c][r] = v;
        }
        a[r][r] += lambda * lambda;
    }
    let y = cholesky_solve(&mut a, e);
    let mut dq = [0.0; ARM_DOF];
    for (k, d) in dq.iter_mut().enumerate() {
        *d = (0..6).map(|r| jac[r][k] * y[r]).sum();
    }
    dq
}

/// Solves `A x = b` for a symmetric positive-definite 6 × 6 `A` (overwritten by its factor).
fn cholesky_solve(a: &mut [[f64; 6]; 6], b: &[f64; 6]) -> [f64; 6] {
    for j in 0..6 {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        // The damping term keeps the matrix positive definite; guard anyway.
        let d = d.max(1e-12).sqrt();
        a[j][j] = d;
        for i in (j + 1)..6 {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    let mut y = *b;
    for i in 0..6 {
        for k in 0..i {
            y[i] -= a[i][k] * y[k];
        }
        y[i] /= a[i][i];
    }
    for i in (0..6).rev() {
        for k in (i + 1)..6 {
            y[i] -= a[k][i] * y[k];
        }
        y[i] /= a[i][i];
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_pose_matches_panda_gym() {
        let kin = PandaKinematics::at([-0.6, 0.0, 0.0]);
        let fk = kin.forward(&Q_NEUTRAL);
        let p = fk.tcp.p;
        assert!(
            (p[0] - 0.038).abs() < 0.01 && p[1].abs() < 0.01 && (p[2] - 0.197).abs() < 0.01,
            "{p:?}"
        );
        // Pointing down.
        assert!(fk.tcp.axis(2)[2] < -0.99, "{:?}", fk.tcp.r);
    }

    #[test]
    fn ik_reaches_a_nearby_target() {
        let kin = PandaKinematics::at([-0.6, 0.0, 0.0]);
        let down = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        let target = [0.1, -0.1, 0.05];
        let q = kin.inverse(&Q_NEUTRAL, target, &down, &IkParams::default());
        let p = kin.forward(&q).tcp.p;
        let err: f64 = (0..3)
            .map(|k| (p[k] - target[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(err < 1e-3, "{p:?}");
    }
}
