//! Why the lander's leg motors are explicit torques: a Rapier 0.36 revolute-joint motor with a
//! bounded torque holds an external torque, but gives no support once the leg is pushed through a
//! contact (Rapier solves joints before contacts and lets contacts win).
//!
//! A fixed "hull" carries a lander leg on a revolute joint (limits [0.4, 0.9] rad, velocity motor
//! -0.3 rad/s towards the lower limit). The leg starts at the lower limit. Case 1 applies an
//! external torque of 30 N·m folding the leg; case 2 pushes a free block up against the leg's foot
//! with 20 N (about 18 N·m about the joint). A motor with max torque 40 should hold both.
//!
//! `cargo run --release -p harness --example leg_motor_under_contact`

use rapier2d::prelude::*;

/// Final joint angle after 50 steps of 1/50 s.
fn final_angle(max_torque: f32, push_with_block: bool) -> f32 {
    let mut world = PhysicsWorld {
        gravity: Vector::ZERO,
        integration_parameters: IntegrationParameters {
            dt: 0.02,
            num_solver_iterations: 8,
            ..IntegrationParameters::default()
        },
        ..PhysicsWorld::default()
    };
    let hull = world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(10.0, 5.0)));
    let anchor2 = Vector::new(-20.0 / 30.0, 18.0 / 30.0);
    let centre = Vector::new(10.0, 5.0) - Rotation::new(0.4) * anchor2;
    let (leg, _) = world.insert(
        RigidBodyBuilder::dynamic()
            .translation(centre)
            .rotation(0.4)
            .can_sleep(false),
        ColliderBuilder::cuboid(2.0 / 30.0, 8.0 / 30.0).density(1.0),
    );
    let joint = RevoluteJointBuilder::new()
        .local_anchor2(anchor2)
        .motor_model(MotorModel::ForceBased)
        .motor_velocity(-0.3, 1.0e5)
        .motor_max_force(max_torque)
        .limits([0.4, 0.9]);
    world.insert_impulse_joint(hull, leg, joint);
    let block = push_with_block.then(|| {
        let foot_y = 5.0 - 0.565;
        let (block, _) = world.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(10.9, foot_y - 0.5))
                .lock_rotations()
                .can_sleep(false),
            ColliderBuilder::cuboid(0.3, 0.5).density(1.0),
        );
        block
    });
    for _ in 0..50 {
        match block {
            Some(block) => {
                world.bodies[block].reset_forces(true);
                world.bodies[block].add_force(Vector::new(0.0, 20.0), true);
            }
            None => {
                world.bodies[leg].reset_torques(true);
                world.bodies[leg].add_torque(30.0, true);
            }
        }
        world.step();
    }
    world.bodies[leg].rotation().angle()
}

fn main() {
    println!("joint angle after 1 s (0.4 = held at the limit, 0.9 = folded)");
    for max_torque in [0.0, 40.0, 400.0] {
        println!(
            "motor max torque {max_torque:5}: external torque 30 -> {:.3}, block pushing 20 N -> {:.3}",
            final_angle(max_torque, false),
            final_angle(max_torque, true)
        );
    }
}
