//! One attempt, from action to verdict: where the theme is placed (or misfired), its
//! release with the jitter impulse, and the judging once it rests, with its record row.

use super::*;

/// Where the theme goes for an action on `surface`: its position (lowest point just above
/// the surface it lands on, or the ground beside it) and the action's point on that surface.
pub(super) fn placement(
    s: &SimSettings,
    action: [f32; 2],
    rot: Quat,
    surface: &Surface,
) -> (Vec3, Vec3) {
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    let [off_x, off_z] = geometry::action_to_offset(
        action,
        s.scene.action.optimum(),
        s.dest_width(),
        s.scene.action.width_per_unit,
    );
    let (off_x, off_z) = (off_x + surface.origin.x, off_z + surface.origin.y);
    let (dlo, dhi) = (surface.lo, surface.hi);
    let overlaps = off_x + lo.x < dhi.x
        && off_x + hi.x > dlo.x
        && off_z + lo.z < dhi.z
        && off_z + hi.z > dlo.z;
    let surface = if overlaps { dhi.y } else { 0.0 };
    let pos = Vec3::new(
        off_x - 0.5 * (lo.x + hi.x),
        surface - lo.y + s.scene.place_gap,
        off_z - 0.5 * (lo.z + hi.z),
    );
    (pos, Vec3::new(off_x, surface, off_z))
}

/// A misfire (`noise.voxsim_misfire`): the theme set down on the ground beside the
/// destination, along the larger offset of `intended`, clear of it by 5 mm.
pub(super) fn misfire_position(s: &SimSettings, intended: Vec3, rot: Quat) -> Vec3 {
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    let (dlo, dhi) = geometry::local_aabb(&s.destination.shape);
    let gap = 0.005;
    let along_x = intended.x.abs() >= intended.z.abs();
    let (mut x, mut z) = (intended.x, intended.z);
    if along_x {
        x = if x >= 0.0 {
            dhi.x - lo.x + gap
        } else {
            dlo.x - hi.x - gap
        };
    } else {
        z = if z >= 0.0 {
            dhi.z - lo.z + gap
        } else {
            dlo.z - hi.z - gap
        };
    }
    Vec3::new(x, -lo.y + s.scene.place_gap, z)
}

/// After a misfire (`noise.voxsim_drag`): `action` on `surface` moved `widths` destination
/// widths toward `lies_at` (where the missed theme lies), along the axis it lies further
/// off on, but never past it.
pub(super) fn dragged_action(
    s: &SimSettings,
    (action, surface): ([f32; 2], &Surface),
    lies_at: Vec3,
    widths: f32,
) -> [f32; 2] {
    let act = &s.scene.action;
    let aim = s.target_of(action, surface);
    let delta = [lies_at.x - aim.x, lies_at.z - aim.z];
    let axis = usize::from(delta[1].abs() > delta[0].abs());
    let shift = (widths * s.dest_width()).min(delta[axis].abs()) * delta[axis].signum();
    let mut out = action;
    out[axis] = (action[axis] + shift / (s.dest_width() * act.width_per_unit)).clamp(0.0, act.n);
    out
}

pub(super) fn start_attempt(
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    mut theme: Query<(&mut Transform, &mut Velocity, &mut ExternalImpulse), With<Theme>>,
    mut released: MessageWriter<Released>,
) {
    if cycle.phase != Phase::Ready {
        return;
    }
    let Some(action) = cycle.pending.take() else {
        return;
    };
    let Some(Ok((mut transform, mut velocity, mut impulse))) =
        cycle.active.map(|e| theme.get_mut(e))
    else {
        return;
    };
    let s = &*settings;
    let noise = s.scene.noise;
    let rot = transform.rotation;
    // Draws happen only for the noise models that are on, so a scene without them gives
    // the same rows as before they existed.
    let placed = if noise.placement_sd > 0.0 {
        let n = s.scene.action.n;
        let mut wobble = |v: f32| {
            let e: f32 = rand_distr::StandardNormal.sample(&mut cycle.rng);
            (v + e * noise.placement_sd).clamp(0.0, n)
        };
        [wobble(action[0]), wobble(action[1])]
    } else {
        action
    };
    let surface = cycle.surface(s);
    let [drag_lo, drag_hi] = noise.voxsim_drag;
    let placed = if cycle.flight.misfire && drag_hi > 0.0 {
        let widths = drag_lo + (drag_hi - drag_lo) * cycle.rng.random::<f32>();
        dragged_action(s, (placed, &surface), transform.translation, widths)
    } else {
        placed
    };
    let misfire = noise.voxsim_misfire > 0.0 && cycle.rng.random::<f32>() < noise.voxsim_misfire;
    let (intended, target) = placement(s, placed, rot, &surface);
    let angle = cycle.rng.random_range(0.0..std::f32::consts::TAU);
    let jitter = if misfire {
        Vec3::ZERO
    } else {
        let vertical = match s.scene.jitter.vertical_axis {
            crate::scene::VerticalAxisJitter::Random => None,
            crate::scene::VerticalAxisJitter::Along(v) => Some(Vec3::from_array(v)),
        };
        geometry::jitter_direction_with(&s.theme.rotat_sym, rot, angle, vertical)
            * s.jitter_magnitude()
    };
    transform.translation = if misfire {
        misfire_position(s, intended, rot)
    } else {
        intended
    };
    *velocity = Velocity::zero();
    impulse.impulse = jitter;
    impulse.torque_impulse = Vec3::ZERO;
    cycle.flight = InFlight {
        rot_before: rot,
        action,
        jitter,
        release_pos: intended,
        misfire,
        ..default()
    };
    cycle.phase = Phase::Settling;
    cycle.edited = true;
    released.write(Released {
        episode: cycle.episode,
        attempt: cycle.attempt + 1,
        action,
        target,
        release: *transform,
        jitter,
    });
}

/// The middle of `shape`'s box rotated by `rot`, relative to its origin.
fn middle(shape: &crate::objects::Shape, rot: Quat) -> Vec3 {
    let (lo, hi) = geometry::aabb(shape, rot);
    0.5 * (lo + hi)
}

pub(super) fn in_contact(ctx: &RapierContext, a: Entity, b: Entity) -> bool {
    ctx.contact_pair(a, b)
        .is_some_and(|p| p.has_any_active_contact())
}

pub(super) fn euler(rot: Quat) -> [f64; 3] {
    let (x, y, z) = rot.to_euler(EulerRot::XYZ);
    [f64::from(x), f64::from(y), f64::from(z)]
}

pub(super) fn v3(v: Vec3) -> [f64; 3] {
    [f64::from(v.x), f64::from(v.y), f64::from(v.z)]
}

/// The record of the attempt just judged (counted in `cycle`, reward `r`, leaving a tower
/// of `height` and put on `surface`), and the observation it leaves: the tower's height and
/// the centre of gravity relative to the surface, in destination widths.
pub(super) fn attempt_record(
    s: &SimSettings,
    cycle: &AttemptCycle,
    transform: &Transform,
    height: u32,
    surface: &Surface,
    r: f64,
) -> (EpisodeRecord, [f32; 3]) {
    let flight = &cycle.flight;
    let rot = transform.rotation;
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    // Positions are the middle of the theme's box, as VoxSim's bounds centre (for the
    // centred shapes exactly the body's origin; a mesh's origin may lie anywhere).
    let centre = transform.translation + 0.5 * (lo + hi);
    let cog_pos = match s.scene.cog_at {
        CogAt::Release => flight.release_pos + middle(&s.theme.shape, flight.rot_before),
        CogAt::Settled => centre,
    };
    let width = s.dest_width();
    let obs = [
        height as f32,
        (cog_pos.x - surface.origin.x) / width,
        (cog_pos.z - surface.origin.y) / width,
    ];
    let record = EpisodeRecord {
        episode: cycle.episode,
        theme_type: s.theme.type_id,
        dest_type: s.destination.type_id,
        rot_before: euler(flight.rot_before),
        tilt_before: f64::from(geometry::tilt(flight.rot_before)),
        action: [f64::from(flight.action[0]), f64::from(flight.action[1])],
        rot_after: euler(rot),
        tilt_after: f64::from(geometry::tilt(rot)),
        jitter: v3(flight.jitter),
        centre_after: v3(centre),
        bbox_size: v3(hi - lo),
        observation: obs.map(f64::from),
        reward: r,
        cum_reward: cycle.cum_reward,
        cum_mean_reward: cycle.cum_reward / f64::from(cycle.attempt),
    };
    (record, obs)
}

/// What a settle step sees of the world: the bodies and their contacts.
#[derive(bevy::ecs::system::SystemParam)]
pub(super) struct Bodies<'w, 's> {
    context: ReadRapierContext<'w, 's>,
    themes: Query<'w, 's, (Entity, &'static Transform, &'static Velocity), With<Theme>>,
    dest: Query<'w, 's, Entity, With<Destination>>,
    ground: Query<'w, 's, Entity, With<Ground>>,
}

/// The theme objects standing in the tower, bottom up: from the destination, each next one
/// touches the one below, not the ground, and has its middle above the one below's top.
fn tower_of(
    s: &SimSettings,
    ctx: &RapierContext,
    (dest, ground): (Entity, Entity),
    pieces: &[(Entity, Transform)],
) -> Vec<Entity> {
    let mut tower = Vec::new();
    let (mut below, mut top) = (dest, dest_top(s));
    while let Some((e, t)) = pieces.iter().find(|(e, t)| {
        !tower.contains(e)
            && t.translation.y >= -1.0
            && in_contact(ctx, *e, below)
            && !in_contact(ctx, *e, ground)
            && t.translation.y + middle(&s.theme.shape, t.rotation).y > top
    }) {
        tower.push(*e);
        below = *e;
        top = s.piece_surface(*e, t).hi.y;
    }
    tower
}

/// The next attempt's theme (the first not in the tower; with a full tower, the top one)
/// and where it goes (the scene's destination, or with `Highest` the tower's top).
fn next_attempt(
    s: &SimSettings,
    cycle: &AttemptCycle,
    pieces: &[(Entity, Transform)],
) -> (Option<Entity>, Surface) {
    let free = cycle.pieces.iter().find(|e| !cycle.tower.contains(e));
    let active = free.or(cycle.tower.last()).copied();
    let below = match free {
        Some(_) => cycle.tower.last(),
        None => cycle.tower.len().checked_sub(2).map(|i| &cycle.tower[i]),
    };
    let surface = match (s.scene.tower.destination, below) {
        (crate::scene::DestinationSelection::Highest, Some(top)) => pieces
            .iter()
            .find(|(e, _)| e == top)
            .map_or_else(|| s.base_surface(), |(e, t)| s.piece_surface(*e, t)),
        _ => s.base_surface(),
    };
    (active, surface)
}

pub(super) fn judge_attempt(
    mut finished: MessageWriter<AttemptFinished>,
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    bodies: Bodies,
) {
    if cycle.phase != Phase::Settling {
        return;
    }
    let (Some(Ok((theme_e, transform, _))), Ok(dest_e), Ok(ground_e), Ok(ctx)) = (
        cycle.active.map(|e| bodies.themes.get(e)),
        bodies.dest.single(),
        bodies.ground.single(),
        bodies.context.single(),
    ) else {
        return;
    };
    let s = &*settings;
    let surface = cycle.surface(s);
    let lost = transform.translation.y < -1.0;
    let on_dest = in_contact(&ctx, theme_e, surface.piece.unwrap_or(dest_e));
    let on_ground = in_contact(&ctx, theme_e, ground_e);
    let settle = &s.scene.settle;
    let still = bodies.themes.iter().all(|(_, _, v)| {
        v.linear.length() < settle.linear_threshold && v.angular.length() < settle.angular_threshold
    });
    if !cycle.flight.settles(s, on_dest, on_ground, still) && !lost {
        return;
    }
    let pieces: Vec<(Entity, Transform)> = cycle
        .pieces
        .iter()
        .filter_map(|e| bodies.themes.get(*e).ok().map(|(e, t, _)| (e, *t)))
        .collect();
    let tower = tower_of(s, &ctx, (dest_e, ground_e), &pieces);
    let flight = cycle.flight;
    let stacked = tower.contains(&theme_e);
    let outcome = if stacked {
        Outcome::Stacked
    } else if flight.touched_dest {
        Outcome::Fell
    } else {
        Outcome::Missed
    };
    cycle.attempt += 1;
    let attempt = cycle.attempt;
    let max_attempts = s.scene.attempts_per_episode;
    let objects = s.scene.tower.objects;
    let (before, after) = (cycle.height(), 1 + tower.len() as u32);
    let r = s.scene.reward.reward(crate::scene::StackChange {
        before,
        after,
        objects,
        attempt,
        max_attempts,
        touched: flight.touched_dest,
    });
    cycle.cum_reward += r;
    let (record, obs) = attempt_record(s, &cycle, transform, after, &surface, r);
    cycle.tower = tower;
    let (active, next) = next_attempt(s, &cycle, &pieces);
    (cycle.active, cycle.surface) = (active, Some(next));
    let terminated = after == objects && !s.scene.use_all_attempts;
    let done = terminated || attempt >= max_attempts;
    cycle.phase = if done {
        Phase::EpisodeOver
    } else {
        Phase::Ready
    };
    finished.write(AttemptFinished(AttemptResult {
        record,
        outcome,
        obs,
        done,
        steps: flight.steps,
        attempt,
        terminated,
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drag_is_measured_from_the_attempts_own_surface() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let scene = Scene::load(&root.join("scenes/tower3.ron")).expect("scene");
        let s = SimSettings::new(&scene, scene.theme("cube").expect("cube"));
        let w = s.dest_width();
        // The tower's top cube lies 0.2 widths along x; the missed theme 0.3 widths past
        // that cube's centre, where the centred action aims: a drag of 0.5 widths stops
        // at the theme, 30 units on (from the destination's centre it would go 50).
        let top = Surface {
            origin: Vec2::new(0.2 * w, 0.0),
            ..s.base_surface()
        };
        let lies_at = Vec3::new(0.5 * w, 0.0, 0.0);
        let dragged = dragged_action(&s, ([500.0, 500.0], &top), lies_at, 0.5);
        assert!((dragged[0] - 530.0).abs() < 1e-3, "{dragged:?}");
        assert_eq!(dragged[1], 500.0);
    }
}
