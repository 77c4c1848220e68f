//! Probe: at which external torque does a Rapier velocity motor (max torque 40) yield?
use rapier2d::prelude::*;

fn main() {
    for &gain in &[1.0e2f32, 1.0e4, 1.0e6] {
        for &model in &[MotorModel::AccelerationBased, MotorModel::ForceBased] {
            for &t in &[20.0f32, 35.0, 39.0, 41.0, 45.0, 60.0] {
                let mut world = PhysicsWorld::default();
                world.gravity = Vector::ZERO;
                world.integration_parameters.dt = 0.02;
                world.integration_parameters.num_solver_iterations = 8;
                let hull = world.insert_body(RigidBodyBuilder::dynamic().translation(Vector::new(0.0, 0.0)));
                world.insert_collider(ColliderBuilder::cuboid(0.5, 0.4).density(5.0).collision_groups(InteractionGroups::none()), Some(hull));
                let anchor2 = Vector::new(-20.0 / 30.0, 18.0 / 30.0);
                let angle = 0.4f32;
                let centre = -(Rotation::new(angle) * anchor2);
                let (leg, _) = world.insert(
                    RigidBodyBuilder::dynamic().translation(centre).rotation(angle).can_sleep(false),
                    ColliderBuilder::cuboid(2.0 / 30.0, 8.0 / 30.0).density(1.0),
                );
                let joint = RevoluteJointBuilder::new()
                    .local_anchor2(anchor2)
                    .motor_model(model)
                    .motor_velocity(-0.3, gain)
                    .motor_max_force(40.0)
                    .limits([0.4, 0.9]);
                world.insert_impulse_joint(hull, leg, joint);
                world.bodies[leg].add_torque(t, true);
                world.bodies[hull].add_torque(-t, true);
                let mut w = 0.0;
                for _ in 0..10 {
                    world.step();
                    w = world.bodies[leg].angvel();
                }
                let a = world.bodies[leg].rotation().angle() - world.bodies[hull].rotation().angle();
                println!("gain {gain:e} {model:?} torque {t}: angle {a:.4} angvel {w:.4}");
            }
        }
    }
}
