//! Spawning the world: the static ground and destination at startup, and each episode's
//! theme at its home position with its start rotation; the colliders of object shapes.

use super::*;

/// The rapier collider of an object's shape.
pub fn collider(shape: &Shape) -> Collider {
    match shape {
        Shape::Cuboid { size } => Collider::cuboid(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0),
        Shape::Ball { diameter } => Collider::ball(diameter / 2.0),
        Shape::Cylinder { diameter, height } => Collider::cylinder(height / 2.0, diameter / 2.0),
        Shape::Capsule { diameter, length } => {
            Collider::capsule_y((length - diameter) / 2.0, diameter / 2.0)
        }
        Shape::Cone { diameter, height } => Collider::cone(height / 2.0, diameter / 2.0),
        Shape::ConvexHull { points } => alone(hull(points)),
        Shape::Ellipsoid { size, taper } => {
            alone(hull(&crate::objects::mesh::ellipsoid_points(*size, *taper)))
        }
        // Loading a mesh gives it at least one part; the mesh's own hull stands in otherwise.
        Shape::Mesh { data, .. } if data.parts.is_empty() => alone(hull(&data.vertices)),
        Shape::Mesh { data, .. } => Collider::compound(
            data.parts
                .iter()
                .map(|part| {
                    let (at, c) = hull(part);
                    (at, Quat::IDENTITY, c)
                })
                .collect(),
        ),
    }
}

/// A collider at offset `at` from the body's origin, on its own.
fn alone((at, c): (Vec3, Collider)) -> Collider {
    if at == Vec3::ZERO {
        c
    } else {
        Collider::compound(vec![(at, Quat::IDENTITY, c)])
    }
}

/// The convex hull of `points` (at no offset); a degenerate (flat) hull falls back to the
/// points' box, at its centre (validation and mesh loading guarantee at least 4 finite
/// points; none gives a 0.1 mm box).
fn hull(points: &[[f32; 3]]) -> (Vec3, Collider) {
    let pts: Vec<Vec3> = points.iter().map(|p| Vec3::from_array(*p)).collect();
    if let Some(c) = Collider::convex_hull(&pts) {
        return (Vec3::ZERO, c);
    }
    let lo = pts.iter().copied().fold(Vec3::MAX, Vec3::min);
    let hi = pts.iter().copied().fold(Vec3::MIN, Vec3::max);
    let (lo, hi) = if pts.is_empty() {
        (Vec3::ZERO, Vec3::ZERO)
    } else {
        (lo, hi)
    };
    let h = (hi - lo).max(Vec3::splat(1e-4)) / 2.0;
    ((lo + hi) / 2.0, Collider::cuboid(h.x, h.y, h.z))
}

/// An object's collider with its material.
pub(super) fn material_bundle(
    def: &ObjectDef,
    collider: Collider,
) -> (Collider, Friction, Restitution, ColliderMassProperties) {
    (
        collider,
        Friction::coefficient(def.material.friction),
        Restitution::coefficient(def.material.restitution),
        ColliderMassProperties::Density(def.material.density),
    )
}

/// Height of the destination's top surface, metres.
pub(super) fn dest_top(settings: &SimSettings) -> f32 {
    let (lo, hi) = geometry::local_aabb(&settings.destination.shape);
    hi.y - lo.y
}

pub(super) fn spawn_static_world(mut commands: Commands, settings: Res<SimSettings>) {
    let ground_half = 5.0;
    commands.spawn((
        Ground,
        Name::new("ground"),
        RigidBody::Fixed,
        Collider::cuboid(ground_half, 0.5, ground_half),
        Friction::coefficient(settings.scene.physics.ground_friction),
        Transform::from_xyz(0.0, -0.5, 0.0),
    ));
    let (lo, _) = geometry::local_aabb(&settings.destination.shape);
    commands.spawn((
        Destination,
        Name::new(settings.destination.pred.clone()),
        RigidBody::Fixed,
        material_bundle(&settings.destination, collider(&settings.destination.shape)),
        Transform::from_xyz(0.0, -lo.y, 0.0),
    ));
}

/// Where theme object `k` waits at the start of an episode: on the ground, the first three
/// widths from the destination, each further one three widths further along.
pub(super) fn home_position(settings: &SimSettings, rot: Quat, k: u32) -> Vec3 {
    let (lo, _) = geometry::aabb(&settings.theme.shape, rot);
    Vec3::new(
        -3.0 * (1.0 + k as f32) * settings.dest_width(),
        -lo.y + settings.scene.place_gap,
        0.0,
    )
}

pub(super) fn start_rotation(mode: StartRotation, rng: &mut ChaCha8Rng) -> Quat {
    match mode {
        StartRotation::Identity => Quat::IDENTITY,
        StartRotation::RandomAxisAligned => {
            let quarter = |r: &mut ChaCha8Rng| {
                f32::from(r.random_range(0u8..4)) * std::f32::consts::FRAC_PI_2
            };
            let (x, y, z) = (quarter(rng), quarter(rng), quarter(rng));
            Quat::from_euler(EulerRot::XYZ, x, y, z)
        }
    }
}

pub(super) fn spawn_episode(
    mut commands: Commands,
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    themes: Query<Entity, With<Theme>>,
    mut started: MessageWriter<EpisodeStarted>,
    mut theme_collider: Local<Option<Collider>>,
) {
    // The theme's collider is built once per theme, not per piece and episode: a hull or
    // a mesh's parts cost more to build than a short episode to play. Forgotten before any
    // return, so that a change of theme is never missed.
    if settings.is_changed() {
        *theme_collider = None;
    }
    let Some((episode, seed)) = cycle.episode_request.take() else {
        return;
    };
    let shape = theme_collider.get_or_insert_with(|| collider(&settings.theme.shape));
    for e in &themes {
        commands.entity(e).despawn();
    }
    cycle.rng = ChaCha8Rng::seed_from_u64(seed);
    let physics = &settings.scene.physics;
    cycle.pieces.clear();
    for k in 0..settings.scene.tower.objects - 1 {
        let rot = start_rotation(settings.scene.start_rotation, &mut cycle.rng);
        let piece = commands
            .spawn((
                Theme,
                Name::new(settings.theme.pred.clone()),
                RigidBody::Dynamic,
                material_bundle(&settings.theme, shape.clone()),
                Velocity::zero(),
                ExternalImpulse::default(),
                Damping {
                    linear_damping: physics.linear_damping,
                    angular_damping: physics.angular_damping,
                },
                Transform::from_translation(home_position(&settings, rot, k)).with_rotation(rot),
                Sleeping {
                    sleeping: settings.scene.start_asleep,
                    ..default()
                },
            ))
            .id();
        cycle.pieces.push(piece);
    }
    cycle.active = cycle.pieces.first().copied();
    cycle.tower.clear();
    cycle.surface = Some(settings.base_surface());
    cycle.edited = true;
    cycle.episode = episode;
    cycle.attempt = 0;
    cycle.cum_reward = 0.0;
    cycle.flight = InFlight::default();
    cycle.phase = Phase::Ready;
    started.write(EpisodeStarted {
        object: settings.theme.pred.clone(),
        episode,
        seed,
    });
}
