//! The Rapier scene: table, fixed robot base, the Panda as a reduced-coordinate multibody (7
//! revolute joints + 2 prismatic fingers, all motor driven) and the dynamic cube.

use rapier3d::prelude::*;

use super::kinematics::{DH, FLANGE_D, HAND_YAW, Q_MAX, Q_MIN};
use super::PandaConfig;

/// Robot base position in the world (m).
pub const BASE_POSITION: [f64; 3] = [-0.6, 0.0, 0.0];
/// Half the cube's edge (m).
pub const CUBE_HALF: f32 = 0.02;
/// Cube mass (kg).
pub const CUBE_MASS: f32 = 1.0;
/// Maximum opening of one finger (m).
pub const FINGER_MAX: f32 = 0.04;
/// Height of the finger joints above the hand frame origin, along the hand's z axis (m).
pub const FINGER_JOINT_Z: f32 = 0.0584;
/// Torque limits of the 7 arm joint motors (N m), as panda-gym.
pub const ARM_MAX_TORQUE: [f32; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 120.0, 120.0];

/// Link masses (kg) of links 1 to 7 (Franka's published dynamic parameters, rounded).
const LINK_MASS: [f32; 7] = [4.97, 0.646, 3.228, 3.587, 1.226, 1.666, 0.735];
const HAND_MASS: f32 = 0.73;

/// Capsules `(a, b, radius)` approximating each link's volume, in the link's DH frame (m).
#[allow(clippy::type_complexity)]
const LINK_CAPSULES: [&[([f32; 3], [f32; 3], f32)]; 7] = [
    &[([0.0, 0.0, -0.19], [0.0, 0.0, 0.0], 0.06)],
    &[([0.0, 0.0, 0.0], [0.0, -0.19, 0.0], 0.06)],
    &[
        ([0.0, 0.0, -0.12], [0.0, 0.0, 0.0], 0.06),
        ([0.0, 0.0, 0.0], [0.0825, 0.0, 0.0], 0.055),
    ],
    &[([0.0, 0.0, 0.0], [-0.0825, 0.12, 0.0], 0.055)],
    &[([0.0, 0.0, -0.26], [0.0, 0.0, 0.0], 0.05)],
    &[([0.0, 0.0, 0.0], [0.088, 0.0, 0.0], 0.05)],
    &[([0.0, 0.0, -0.02], [0.0, 0.0, 0.06], 0.045)],
];

/// The built physics world and the handles the environment needs.
pub struct Scene {
    /// The Rapier world (bodies, colliders, multibody joints, pipeline).
    pub world: PhysicsWorld,
    /// The arm multibody.
    pub arm: MultibodyIndex,
    /// Multibody link ids of joints 1..7 (arm) then the two fingers.
    pub link_ids: [usize; 9],
    /// The cube's rigid body.
    pub cube: RigidBodyHandle,
}

fn v(a: [f32; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

fn combine(c: ColliderBuilder, friction: f32) -> ColliderBuilder {
    // PyBullet multiplies the two friction coefficients of a contact pair.
    c.friction(friction)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
}

/// Rotation mapping the joint-local x axis (Rapier's motor axis) onto the DH z axis.
fn x_to_z() -> Rotation {
    Rotation::from_rotation_y(-std::f32::consts::FRAC_PI_2)
}

/// Builds a fresh scene with the arm at `q_arm`, fingers closed and the cube centre at `cube_xy`.
pub fn build(cfg: &PandaConfig, q_arm: &[f64; 7], cube_xy: [f32; 2]) -> Scene {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    let ip = &mut world.integration_parameters;
    ip.dt = cfg.dt;
    ip.num_solver_iterations = cfg.solver_iterations;
    ip.num_internal_pgs_iterations = cfg.pgs_iterations;
    ip.normalized_allowed_linear_error = 0.001;
    // Rapier's contact recycling keeps a pair's old contact points while the pair has moved less
    // than 5 cm (0.05 length units) since its last full update: far too coarse for 2 cm finger
    // pads and a 4 cm cube. Stale finger-cube manifolds pressed the cube into the table and
    // dragged it along although the pad was 1.7 cm away, so every pair is recomputed every step.
    ip.contact_recycling = false;
    ip.normalized_prediction_distance = 0.01;
    ip.contact_softness = SpringCoefficients::new(cfg.contact_frequency, cfg.contact_damping_ratio);

    // Table: 1.1 x 0.7 x 0.4, top at z = 0, x in [-0.85, 0.25].
    let table = world
        .bodies
        .insert(RigidBodyBuilder::fixed().translation(Vector::new(-0.3, 0.0, -0.2)));
    world.colliders.insert_with_parent(
        combine(ColliderBuilder::cuboid(0.55, 0.35, 0.2), 0.5),
        table,
        &mut world.bodies,
    );
    // The floor 0.4 m below the table top (panda-gym's plane), where a dropped cube comes to rest.
    world.colliders.insert_with_parent(
        combine(ColliderBuilder::cuboid(3.0, 3.0, 0.1), 0.5)
            .translation(Vector::new(0.3, 0.0, -0.3)),
        table,
        &mut world.bodies,
    );

    // Fixed base (the multibody's root link).
    let base_pos = Vector::new(
        BASE_POSITION[0] as f32,
        BASE_POSITION[1] as f32,
        BASE_POSITION[2] as f32,
    );
    let base = world
        .bodies
        .insert(RigidBodyBuilder::fixed().translation(base_pos));
    world.colliders.insert_with_parent(
        combine(
            ColliderBuilder::capsule_z(0.04, 0.07).translation(Vector::new(0.0, 0.0, 0.07)),
            0.5,
        ),
        base,
        &mut world.bodies,
    );

    let mut parent = base;
    let mut handles = Vec::with_capacity(9);
    for i in 0..7 {
        let body = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(base_pos)
                .can_sleep(false)
                .gravity_scale(cfg.arm_gravity_scale),
        );
        let caps = LINK_CAPSULES[i];
        let per = LINK_MASS[i] / caps.len() as f32;
        for &(a, b, r) in caps {
            world.colliders.insert_with_parent(
                combine(ColliderBuilder::capsule_from_endpoints(v(a), v(b), r), 0.5).mass(per),
                body,
                &mut world.bodies,
            );
        }
        if i == 6 {
            // The hand housing, rigidly mounted on the flange (rotated -45 degrees about z).
            let hand = hand_pose();
            world.colliders.insert_with_parent(
                combine(ColliderBuilder::cuboid(0.03, 0.1, 0.03), 0.5)
                    .position(hand * Pose::from_translation(Vector::new(0.0, 0.0, 0.03)))
                    .mass(HAND_MASS),
                body,
                &mut world.bodies,
            );
        }
        let row = &DH[i];
        let frame1 = Pose::from_parts(
            Vector::new(row.a as f32, 0.0, 0.0),
            Rotation::from_rotation_x(row.alpha as f32) * x_to_z(),
        );
        let frame2 = Pose::from_parts(Vector::new(0.0, 0.0, -(row.d as f32)), x_to_z());
        let mut joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(frame1)
            .local_frame2(frame2)
            .limits(JointAxis::AngX, [Q_MIN[i] as f32, Q_MAX[i] as f32])
            .build();
        joint
            .set_motor_model(JointAxis::AngX, MotorModel::AccelerationBased)
            .set_motor(
                JointAxis::AngX,
                q_arm[i] as f32,
                0.0,
                cfg.arm_stiffness,
                cfg.arm_damping,
            )
            .set_motor_max_force(JointAxis::AngX, ARM_MAX_TORQUE[i]);
        handles.push(
            world
                .multibody_joints
                .insert(parent, body, joint, true)
                .expect("a fresh chain link always forms a valid multibody"),
        );
        parent = body;
    }
    let link7 = parent;

    // Fingers: prismatic along the hand's +y / -y, each 0 to 0.04 m.
    for side in [1.0f32, -1.0] {
        let body = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(base_pos)
                .can_sleep(false)
                .gravity_scale(cfg.arm_gravity_scale),
        );
        // Finger frame: x = opening direction, z = hand z (towards the fingertips).
        // The pad's inner face is at x = 0 (the joint coordinate is the face's offset).
        world.colliders.insert_with_parent(
            combine(
                ColliderBuilder::cuboid(0.01, 0.01, 0.025),
                cfg.finger_friction,
            )
            .translation(Vector::new(0.01, 0.0, 0.03))
            .mass(cfg.finger_mass),
            body,
            &mut world.bodies,
        );
        let frame1 = hand_pose()
            * Pose::from_parts(
                Vector::new(0.0, 0.0, FINGER_JOINT_Z),
                Rotation::from_rotation_z(side * std::f32::consts::FRAC_PI_2),
            );
        let mut joint = GenericJointBuilder::new(JointAxesMask::LOCKED_PRISMATIC_AXES)
            .local_frame1(frame1)
            .local_frame2(Pose::IDENTITY)
            .limits(JointAxis::LinX, [0.0, FINGER_MAX])
            .build();
        joint
            .set_motor_model(JointAxis::LinX, MotorModel::ForceBased)
            .set_motor(
                JointAxis::LinX,
                0.0,
                0.0,
                cfg.finger_stiffness,
                cfg.finger_damping,
            )
            .set_motor_max_force(JointAxis::LinX, cfg.finger_max_force);
        handles.push(
            world
                .multibody_joints
                .insert(link7, body, joint, true)
                .expect("a fresh finger link always forms a valid multibody"),
        );
    }

    // Put the arm in its initial configuration.
    let arm = world
        .multibody_joints
        .rigid_body_link(base)
        .expect("the base is the multibody root")
        .multibody;
    let mut link_ids = [0usize; 9];
    for (k, h) in handles.iter().enumerate() {
        link_ids[k] = world
            .multibody_joints
            .get(*h)
            .map(|(_, id)| id)
            .expect("joint was just inserted");
    }
    {
        let mb = world
            .multibody_joints
            .get_multibody_mut(arm)
            .expect("multibody exists");
        mb.set_self_contacts_enabled(false);
        // Collapse the fixed root to zero degrees of freedom before indexing the coordinates.
        mb.forward_kinematics(&world.bodies, true);
        let ndofs = mb.ndofs();
        let mut disp = vec![0.0f32; ndofs];
        for (k, &id) in link_ids.iter().enumerate().take(7) {
            let link = mb.link(id).expect("link exists");
            disp[link.assembly_id()] = q_arm[k] as f32;
        }
        mb.apply_displacements(&disp);
        for (k, &id) in link_ids.iter().enumerate() {
            let link = mb.link(id).expect("link exists");
            let a = link.assembly_id();
            mb.armature_mut()[a] = if k < 7 {
                cfg.arm_armature
            } else {
                cfg.finger_armature
            };
            mb.damping_mut()[a] = if k < 7 { cfg.arm_joint_damping } else { 0.0 };
        }
        mb.forward_kinematics(&world.bodies, false);
        mb.update_rigid_bodies(&mut world.bodies, true);
    }

    // The cube: a free dynamic body, never attached.
    let cube = world.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(cube_xy[0], cube_xy[1], CUBE_HALF))
            .can_sleep(false),
    );
    world.colliders.insert_with_parent(
        combine(
            ColliderBuilder::cuboid(CUBE_HALF, CUBE_HALF, CUBE_HALF),
            0.5,
        )
        .mass(CUBE_MASS),
        cube,
        &mut world.bodies,
    );

    Scene {
        world,
        arm,
        link_ids,
        cube,
    }
}

/// The hand frame in link 7's frame: the flange offset then -45 degrees about z.
pub fn hand_pose() -> Pose {
    Pose::from_parts(
        Vector::new(0.0, 0.0, FLANGE_D as f32),
        Rotation::from_rotation_z(HAND_YAW as f32),
    )
}
