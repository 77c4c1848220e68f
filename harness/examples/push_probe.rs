//! Probe: fixed hull, leg with motor; a free block pushed up against the foot with force F.
use rapier2d::prelude::*;

fn main() {
    for &(f, torque) in &[(20.0f32, 40.0f32), (20.0, 0.0), (100.0, 400.0)] {
        let mut world = PhysicsWorld::default();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = 0.02;
        world.integration_parameters.num_solver_iterations = 8;
        let hull = world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(10.0, 5.0)));
        let anchor2 = Vector::new(-20.0 / 30.0, 18.0 / 30.0);
        let angle = 0.4f32;
        let centre = Vector::new(10.0, 5.0) - Rotation::new(angle) * anchor2;
        let (leg, _) = world.insert(
            RigidBodyBuilder::dynamic().translation(centre).rotation(angle).can_sleep(false).additional_solver_iterations(std::env::var("EXTRA").ok().and_then(|s| s.parse().ok()).unwrap_or(0)),
            ColliderBuilder::cuboid(2.0 / 30.0, 8.0 / 30.0).density(1.0),
        );
        let joint = RevoluteJointBuilder::new()
            .local_anchor2(anchor2)
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(-0.3, 1e5)
            .motor_max_force(torque)
            .limits([0.4, 0.9]);
        world.insert_impulse_joint(hull, leg, joint);
        let foot_y = 5.0 - 0.565;
        let (block, _) = world.insert(
            RigidBodyBuilder::dynamic().translation(Vector::new(10.9, foot_y - 0.5)).lock_rotations().can_sleep(false),
            ColliderBuilder::cuboid(0.3, 0.5).density(1.0),
        );
        for t in 0..50 {
            world.bodies[block].reset_forces(true);
            world.bodies[block].add_force(Vector::new(0.0, f), true);
            world.step();
            if t % 10 == 9 {
                let a = world.bodies[leg].rotation().angle();
                println!("F {f} max torque {torque} t {t}: leg angle {a:.4} block y {:.4}", world.bodies[block].translation().y);
            }
        }
    }
}
