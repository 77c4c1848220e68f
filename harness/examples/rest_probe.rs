//! Probe: does the lander rest on its legs on flat ground?
use rapier2d::prelude::*;

fn main() {
    let iters: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let torque: f32 = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(40.0);
    let density: f32 = std::env::args().nth(3).and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let mut world = PhysicsWorld::default();
    world.gravity = Vector::new(0.0, -10.0);
    world.integration_parameters.dt = 0.02;
    world.integration_parameters.num_solver_iterations = iters;
    world.integration_parameters.contact_recycling = false;
    if std::env::var("NOSTAB").is_ok() { world.integration_parameters.num_internal_stabilization_iterations = 0; }
    if std::env::var("WSJ").is_ok() { world.integration_parameters.warmstart_joints = true; }
    if std::env::var("PGS").is_ok() { world.integration_parameters.num_internal_pgs_iterations = 4; }
    let g1 = InteractionGroups::new(Group::GROUP_1, Group::ALL, InteractionTestMode::And);
    let g2 = InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And);
    let gb = world.insert_body(RigidBodyBuilder::fixed());
    world.insert_collider(
        ColliderBuilder::polyline(vec![Vector::new(20.0, 0.0), Vector::new(0.0, 0.0), Vector::new(0.0, 3.3), Vector::new(20.0, 3.3)], None)
            .friction(0.1).collision_groups(g1),
        Some(gb),
    );
    let poly: Vec<Vector> = [(-14.0f32, 17.0f32), (-17.0, 0.0), (-17.0, -10.0), (17.0, -10.0), (17.0, 0.0), (14.0, 17.0)]
        .iter().map(|&(x, y)| Vector::new(x / 30.0, y / 30.0)).collect();
    let high = std::env::var("HIGH").is_ok();
    let (x0, y0) = (10.0f32, if high { 10.0 } else { 3.3 + 0.6 });
    if high { world.gravity = Vector::ZERO; }
    let (lander, _) = world.insert(
        RigidBodyBuilder::dynamic().translation(Vector::new(x0, y0)).can_sleep(false),
        ColliderBuilder::convex_polyline(poly).unwrap().density(density).friction(0.1).collision_groups(g2),
    );
    let mut legs = vec![];
    let sides: Vec<f32> = if std::env::args().nth(5).is_some() { vec![-1.0] } else { vec![-1.0, 1.0] };
    for side in sides {
        let angle = -side * 0.4;
        let anchor2 = Vector::new(side * 20.0 / 30.0, 18.0 / 30.0);
        let centre = Vector::new(x0, y0) - Rotation::new(angle) * anchor2;
        let (leg, _) = world.insert(
            RigidBodyBuilder::dynamic().translation(centre).rotation(angle).can_sleep(false),
            ColliderBuilder::cuboid(2.0 / 30.0, 8.0 / 30.0).density(1.0).friction(0.2).collision_groups(if std::env::var("GHOST").is_ok() { InteractionGroups::none() } else { g2 }),
        );
        let limits = if side < 0.0 { [0.4, 0.9] } else { [-0.9, -0.4] };
        let joint = RevoluteJointBuilder::new()
            .local_anchor2(anchor2)
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(0.3 * side * std::env::args().nth(4).and_then(|s| s.parse::<f32>().ok()).unwrap_or(1.0), 1e5)
            .motor_max_force(torque)
            .limits(limits);
        if std::env::var("MB").is_ok() { world.insert_multibody_joint(lander, leg, joint).unwrap(); } else if std::env::var("NOLIM").is_ok() { let mut j = joint.build(); j.data.limit_axes = JointAxesMask::empty(); world.insert_impulse_joint(lander, leg, j); } else { world.insert_impulse_joint(lander, leg, joint); }
        legs.push(leg);
    }
    for t in 0..std::env::var("T").ok().and_then(|s| s.parse().ok()).unwrap_or(80) {
        if high || std::env::var("GHOST").is_ok() { world.bodies[legs[0]].reset_torques(true); world.bodies[legs[0]].add_torque(30.0, true); world.bodies[lander].reset_torques(true); world.bodies[lander].add_torque(-30.0, true); }
        world.step();
        let b = &world.bodies[lander];
        let a = b.rotation().angle();
        let la: Vec<f32> = legs.iter().map(|&l| world.bodies[l].rotation().angle() - a).collect();
        if t < 8 {
            for pair in world.narrow_phase.contact_pairs() {
                for m in pair.manifolds() {
                    println!("   pair {:?}-{:?} normal {:?} pts {:?} solver {:?}", pair.collider1, pair.collider2, m.data.normal, m.points.iter().map(|p| (p.dist, p.data.impulse)).collect::<Vec<_>>(), m.data.solver_contacts.iter().map(|c| (c.anchor1, c.dist)).collect::<Vec<_>>());
                }
            }
        }
        if t % 5 == 0 {
            println!("{t:3} y {:.4} vy {:.4} angle {:.4} legs {:?} legv {:?}", b.translation().y, b.linvel().y, a, la,
                legs.iter().map(|&l| world.bodies[l].linvel().length()).collect::<Vec<_>>());
        }
    }
}
