//! The Box2D-on-Rapier simulation of the lander: the world of one episode, its bodies, joints,
//! leg regimes and contact rules (the module docs of [`super`] say how each Box2D behaviour is
//! reproduced). The task (observation, reward, termination) is in `mod.rs`.

use super::*;

/// The Rapier world of one episode.
pub(super) struct Sim {
    pub(super) world: PhysicsWorld,
    pub(super) lander: RigidBodyHandle,
    pub(super) legs: [RigidBodyHandle; 2],
    pub(super) hull: ColliderHandle,
    pub(super) leg_colliders: [ColliderHandle; 2],
    pub(super) ground: ColliderHandle,
    /// Whether each leg is welded to the hull (its collider on the hull body, its own body and joint
    /// disabled) or jointed (its collider on its own body, sprung by [`Sim::apply_leg_springs`]).
    pub(super) welded: [bool; 2],
    /// The hull collider's own centre of mass in the hull body's frame (the body's centre of mass
    /// moves while legs are welded to it; the hull's observed velocity is taken at this point).
    pub(super) hull_com: Vector,
    /// Which motions of the hull [`HULL_GROUND_DAMPING`] damps while a leg touches the ground.
    pub(super) ground_damping: GroundDamping,
}

/// Which motions of the hull [`HULL_GROUND_DAMPING`] damps while a leg touches the ground (the
/// module docs of [`super`], "Wind", say why the two differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum GroundDamping {
    /// Every motion, with Rapier's linear and angular damping (the calm lander).
    All,
    /// Vertical and angular motion, and horizontal motion only while both legs are welded (the
    /// windy lander): a lander standing on both legs held by their motors is Box2D's rigid body
    /// on static friction, as on the calm lander; otherwise horizontal motion is left to the
    /// ground's friction, as in Box2D, so a lander the wind carries sideways slides on touchdown
    /// instead of stopping within a few steps.
    HorizontalWhenHeld,
}

impl Sim {
    /// Builds the world: terrain polyline through `(chunk_x[i], smooth_y[i])`, the hull at the top
    /// centre and the two legs on their joints.
    pub(super) fn new(smooth_y: &[f32; CHUNKS], ground_damping: GroundDamping) -> Self {
        let integration_parameters = IntegrationParameters {
            dt: 1.0 / FPS,
            num_solver_iterations: SOLVER_ITERATIONS,
            contact_recycling: false,
            ..IntegrationParameters::default()
        };
        let mut world = PhysicsWorld {
            gravity: Vector::new(0.0, GRAVITY),
            integration_parameters,
            ..PhysicsWorld::default()
        };

        let ground_groups =
            InteractionGroups::new(Group::GROUP_1, Group::ALL, InteractionTestMode::And);
        let lander_groups =
            InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And);

        // Terrain: Gymnasium's bottom edge plus one edge per chunk, as one static polyline.
        let mut vertices = Vec::with_capacity(CHUNKS + 2);
        vertices.push(Vector::new(W, 0.0));
        vertices.push(Vector::new(0.0, 0.0));
        for (i, &y) in smooth_y.iter().enumerate() {
            vertices.push(Vector::new(W / (CHUNKS as f32 - 1.0) * i as f32, y));
        }
        let ground_body = world.insert_body(RigidBodyBuilder::fixed());
        let ground = world.insert_collider(
            ColliderBuilder::polyline(vertices, None)
                .friction(0.1)
                .friction_combine_rule(CoefficientCombineRule::GeometricMean)
                .restitution(0.0)
                .collision_groups(ground_groups),
            Some(ground_body),
        );

        let (x0, y0) = (W / 2.0, H);
        let hull_points: Vec<Vector> = LANDER_POLY
            .iter()
            .map(|&(x, y)| Vector::new(x / SCALE, y / SCALE))
            .collect();
        // The hull polygon is a fixed convex polygon, so this cannot fail.
        let hull_shape =
            ColliderBuilder::convex_polyline(hull_points).expect("the lander polygon is convex");
        let (lander, hull) = world.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(x0, y0))
                .can_sleep(false),
            hull_shape
                .density(5.0)
                .friction(0.1)
                .friction_combine_rule(CoefficientCombineRule::GeometricMean)
                .restitution(0.0)
                .collision_groups(lander_groups),
        );

        let mut legs = [lander; 2];
        let mut leg_colliders = [hull; 2];
        for (k, side) in [-1.0f32, 1.0].into_iter().enumerate() {
            // Joint angle (leg minus hull) at rest: +0.4 for side -1, -0.4 for side +1.
            let angle = -side * LEG_REST_ANGLE;
            let anchor2 = Vector::new(side * LEG_AWAY / SCALE, LEG_DOWN / SCALE);
            let centre = Vector::new(x0, y0) - Rotation::new(angle) * anchor2;
            let (leg, leg_collider) = world.insert(
                RigidBodyBuilder::dynamic()
                    .translation(centre)
                    .rotation(angle)
                    .can_sleep(false),
                ColliderBuilder::cuboid(LEG_W / SCALE, LEG_H / SCALE)
                    .density(1.0)
                    .friction(0.2)
                    .friction_combine_rule(CoefficientCombineRule::GeometricMean)
                    .restitution(0.0)
                    .collision_groups(lander_groups),
            );
            let limits = if side < 0.0 {
                [LEG_REST_ANGLE, LEG_MAX_ANGLE]
            } else {
                [-LEG_MAX_ANGLE, -LEG_REST_ANGLE]
            };
            let joint = RevoluteJointBuilder::new()
                .local_anchor1(Vector::ZERO)
                .local_anchor2(anchor2)
                .contacts_enabled(false)
                .limits(limits);
            world.insert_impulse_joint(lander, leg, joint);
            legs[k] = leg;
            leg_colliders[k] = leg_collider;
        }

        let hull_com = world.colliders[hull].mass_properties().local_com;
        Sim {
            world,
            lander,
            legs,
            hull,
            leg_colliders,
            ground,
            welded: [false; 2],
            hull_com,
            ground_damping,
        }
    }

    /// Box2D's leg motors as an explicit torque pair (see the module docs), and the hull's damping
    /// while a leg touches the ground. `leg_contact` is the contact state of the previous step.
    pub(super) fn apply_leg_springs(&mut self, leg_contact: [bool; 2]) {
        let hull = &self.world.bodies[self.lander];
        let (hull_angle, hull_omega) = (hull.rotation().angle(), hull.angvel());
        let mut hull_torque = 0.0;
        for (k, side) in [-1.0f32, 1.0].into_iter().enumerate() {
            let leg = &mut self.world.bodies[self.legs[k]];
            leg.reset_torques(false);
            if self.welded[k] {
                // Held rigidly by the weld: no spring, no damping.
                continue;
            }
            // How far the leg is folded past its resting limit (rad, >= 0 when folded).
            let joint_angle = wrap_angle(leg.rotation().angle() - hull_angle);
            let folded = -side * joint_angle - LEG_REST_ANGLE;
            let spring = side * LEG_SPRING_TORQUE * (folded / LEG_SPRING_RAMP).clamp(0.0, 1.0);
            let gain = if leg_contact[k] {
                LEG_DAMPING_GROUND
            } else {
                LEG_DAMPING_AIR
            };
            let damping = -gain * (leg.angvel() - hull_omega);
            let torque = (spring + damping).clamp(-LEG_SPRING_TORQUE, LEG_SPRING_TORQUE);
            leg.add_torque(torque, true);
            hull_torque -= torque;
        }
        let hull = &mut self.world.bodies[self.lander];
        hull.add_torque(hull_torque, true);
        let damping = if leg_contact[0] || leg_contact[1] {
            HULL_GROUND_DAMPING
        } else {
            0.0
        };
        let held = self.welded[0] && self.welded[1];
        match self.ground_damping {
            GroundDamping::All => hull.set_linear_damping(damping),
            GroundDamping::HorizontalWhenHeld if held => hull.set_linear_damping(damping),
            GroundDamping::HorizontalWhenHeld => {
                hull.set_linear_damping(0.0);
                // Rapier's damping scales the velocity by 1 / (1 + c·dt) over a step; the same
                // change of the vertical velocity (from the step's start) as a force.
                let dt = self.world.integration_parameters.dt;
                let vy = hull.linvel().y;
                let force = -hull.mass() * vy * damping / (1.0 + damping * dt);
                hull.add_force(Vector::new(0.0, force), true);
            }
        }
        hull.set_angular_damping(damping);
    }

    /// Whether collider `a` touches the ground (a contact point within [`CONTACT_DISTANCE`]).
    pub(super) fn touches_ground(&self, a: ColliderHandle) -> bool {
        self.world
            .narrow_phase
            .contact_pair(a, self.ground)
            .is_some_and(|pair| {
                pair.manifolds()
                    .iter()
                    .any(|m| m.points.iter().any(|p| p.dist <= CONTACT_DISTANCE))
            })
    }

    /// Linear velocity and angular velocity of the hull, as Box2D's hull body has them: at the hull
    /// collider's own centre of mass (with welded legs the Rapier body's centre of mass is that of
    /// hull and welded legs together).
    pub(super) fn hull_velocity(&self) -> (Vector, f32) {
        let hull = &self.world.bodies[self.lander];
        let linvel = if self.welded[0] || self.welded[1] {
            hull.velocity_at_point(hull.position() * self.hull_com)
        } else {
            hull.linvel()
        };
        (linvel, hull.angvel())
    }

    /// Linear and angular velocity of leg `k`: its own body's while jointed; while welded, the hull's
    /// velocity at the leg's centre (what Box2D measures for a leg its motor holds at the limit).
    pub(super) fn leg_velocity(&self, k: usize) -> (Vector, f32) {
        if self.welded[k] {
            let hull = &self.world.bodies[self.lander];
            let centre = self.world.colliders[self.leg_colliders[k]]
                .position()
                .translation;
            (hull.velocity_at_point(centre), hull.angvel())
        } else {
            let leg = &self.world.bodies[self.legs[k]];
            (leg.linvel(), leg.angvel())
        }
    }

    /// End-of-step speeds (linear, |angular|) of hull, leg 0 and leg 1.
    pub(super) fn speeds(&self) -> [(f32, f32); 3] {
        let (v, w) = self.hull_velocity();
        let (v0, w0) = self.leg_velocity(0);
        let (v1, w1) = self.leg_velocity(1);
        [
            (v.length(), w.abs()),
            (v0.length(), w0.abs()),
            (v1.length(), w1.abs()),
        ]
    }

    /// Whether every body of the lander is below both rest speeds.
    pub(super) fn below_rest_speeds(&self) -> bool {
        self.speeds()
            .iter()
            .all(|&(v, w)| v < REST_LINEAR_SPEED && w < REST_ANGULAR_SPEED)
    }

    /// How far leg `k` is folded past its resting limit (rad, >= 0 when folded).
    pub(super) fn fold(&self, k: usize) -> f32 {
        let side = LEG_SIDES[k];
        let hull_angle = self.world.bodies[self.lander].rotation().angle();
        let leg_angle = self.world.colliders[self.leg_colliders[k]]
            .position()
            .rotation
            .angle();
        -side * wrap_angle(leg_angle - hull_angle) - LEG_REST_ANGLE
    }

    /// Torque (N·m) of the ground's contact forces on leg `k` during the last step about the leg's
    /// joint anchor (the hull origin), positive in the direction that folds the leg: the normal and
    /// friction impulses of the pair's solver contacts, divided by the step, at the contact points.
    pub(super) fn ground_fold_torque(&self, k: usize) -> f32 {
        let collider = self.leg_colliders[k];
        let Some(pair) = self.world.narrow_phase.contact_pair(collider, self.ground) else {
            return 0.0;
        };
        // Impulses are those applied to collider1's body; the leg's are their opposite if it is
        // collider2.
        let sign = if pair.collider1 == collider {
            1.0
        } else {
            -1.0
        };
        let anchor = self.world.bodies[self.lander].translation();
        let dt = self.world.integration_parameters.dt;
        let mut torque = 0.0;
        for manifold in pair.solver_manifolds() {
            // The solver pushes body 1 along -normal, with friction along its perpendicular.
            let dir = -manifold.data.normal;
            let tangent = Vector::new(-dir.y, dir.x);
            for contact in &manifold.data.solver_contacts {
                let id = contact.contact_indices()[0] as usize;
                let Some(point) = manifold.points.get(id) else {
                    continue;
                };
                let impulse = dir * point.data.impulse + tangent * point.data.tangent_impulse.x;
                let force = impulse * (sign / dt);
                let (p1, p2) = manifold
                    .data
                    .solver_contact_world_points(contact, &self.world.bodies);
                let at = (p1 + p2) * 0.5 - anchor;
                torque += at.perp_dot(force);
            }
        }
        // A positive (counter-clockwise) torque folds the leg on side -1, a negative one the leg on
        // side +1.
        -LEG_SIDES[k] * torque
    }

    /// Welds leg `k` to the hull at its current pose relative to the hull: its collider moves to
    /// the hull body, its own body (and with it the joint) is disabled.
    pub(super) fn weld(&mut self, k: usize) {
        let collider = self.leg_colliders[k];
        let hull_pose = *self.world.bodies[self.lander].position();
        let leg_pose = *self.world.colliders[collider].position();
        let relative = hull_pose.inv_mul(&leg_pose);
        // The pose relative to the new parent is set first: `set_parent` keeps it and attaches
        // the collider's mass to the hull with it.
        self.world.colliders[collider].set_position_wrt_parent(relative);
        self.world
            .colliders
            .set_parent(collider, Some(self.lander), &mut self.world.bodies);
        self.world.bodies[self.legs[k]].set_enabled(false);
        self.welded[k] = true;
    }

    /// Releases welded leg `k`: its body is re-enabled where the collider is, moving with the
    /// hull's velocity there, and takes the collider back; the joint re-enables with the body.
    pub(super) fn release(&mut self, k: usize) {
        let collider = self.leg_colliders[k];
        let pose = *self.world.colliders[collider].position();
        let hull = &self.world.bodies[self.lander];
        let (linvel, angvel) = (hull.velocity_at_point(pose.translation), hull.angvel());
        let leg = &mut self.world.bodies[self.legs[k]];
        leg.set_enabled(true);
        leg.set_position(pose, true);
        leg.set_linvel(linvel, true);
        leg.set_angvel(angvel, true);
        self.world.colliders[collider].set_position_wrt_parent(Pose::IDENTITY);
        self.world
            .colliders
            .set_parent(collider, Some(self.legs[k]), &mut self.world.bodies);
        self.welded[k] = false;
    }

    /// The two-regime leg model (see the module docs), after a step with contact state
    /// `leg_contact`: a welded leg is released when it left the ground or the ground's load on it
    /// exceeds the 40 N·m the motor can hold; a jointed leg on the ground, folded by less than the
    /// spring ramp and turning relative to the hull slower than [`LEG_WELD_ANGULAR_SPEED`], is
    /// welded. A leg released in this call is not welded again before the next step.
    pub(super) fn update_leg_regimes(&mut self, leg_contact: [bool; 2]) {
        for (k, touching) in leg_contact.into_iter().enumerate() {
            if self.welded[k] {
                if !touching || self.ground_fold_torque(k) > LEG_SPRING_TORQUE {
                    self.release(k);
                }
            } else if touching && self.fold(k) < LEG_SPRING_RAMP {
                let hull_omega = self.world.bodies[self.lander].angvel();
                let relative = self.world.bodies[self.legs[k]].angvel() - hull_omega;
                if relative.abs() < LEG_WELD_ANGULAR_SPEED {
                    self.weld(k);
                }
            }
        }
    }
}
