//! One attempt, from action to verdict: where the theme is placed (or misfired), its
//! release with the jitter impulse, and the judging once it rests, with its record row.

use super::*;

/// Where the theme goes for an action: its position (lowest point just above the surface it
/// lands on) and the action's point on that surface.
pub(super) fn placement(s: &SimSettings, action: [f32; 2], rot: Quat) -> (Vec3, Vec3) {
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    let [off_x, off_z] = geometry::action_to_offset(
        action,
        s.scene.action.optimum(),
        s.dest_width(),
        s.scene.action.width_per_unit,
    );
    let (dlo, dhi) = geometry::local_aabb(&s.destination.shape);
    let overlaps = off_x + lo.x < dhi.x
        && off_x + hi.x > dlo.x
        && off_z + lo.z < dhi.z
        && off_z + hi.z > dlo.z;
    let surface = if overlaps { dest_top(s) } else { 0.0 };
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

/// After a misfire (`noise.voxsim_drag`): `action` moved `widths` destination widths
/// toward `lies_at` (where the missed theme lies), along the axis it lies further off on,
/// but never past it.
pub(super) fn dragged_action(
    s: &SimSettings,
    action: [f32; 2],
    lies_at: Vec3,
    widths: f32,
) -> [f32; 2] {
    let act = &s.scene.action;
    let aim = s.target_of(action);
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
    let Ok((mut transform, mut velocity, mut impulse)) = theme.single_mut() else {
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
    let [drag_lo, drag_hi] = noise.voxsim_drag;
    let placed = if cycle.flight.misfire && drag_hi > 0.0 {
        let widths = drag_lo + (drag_hi - drag_lo) * cycle.rng.random::<f32>();
        dragged_action(s, placed, transform.translation, widths)
    } else {
        placed
    };
    let misfire = noise.voxsim_misfire > 0.0 && cycle.rng.random::<f32>() < noise.voxsim_misfire;
    let (intended, target) = placement(s, placed, rot);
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

/// The record of the attempt just judged (counted in `cycle`, reward `r`), and the
/// observation it leaves: stacked height and the centre of gravity in destination widths.
pub(super) fn attempt_record(
    s: &SimSettings,
    cycle: &AttemptCycle,
    transform: &Transform,
    stacked: bool,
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
    let height = if stacked { 2.0 } else { 1.0 };
    let obs = [height, cog_pos.x / width, cog_pos.z / width];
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

pub(super) fn judge_attempt(
    mut finished: MessageWriter<AttemptFinished>,
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    context: ReadRapierContext,
    theme: Query<(Entity, &Transform, &Velocity), With<Theme>>,
    dest: Query<Entity, With<Destination>>,
    ground: Query<Entity, With<Ground>>,
) {
    if cycle.phase != Phase::Settling {
        return;
    }
    let (Ok((theme_e, transform, velocity)), Ok(dest_e), Ok(ground_e), Ok(ctx)) = (
        theme.single(),
        dest.single(),
        ground.single(),
        context.single(),
    ) else {
        return;
    };
    let s = &*settings;
    let lost = transform.translation.y < -1.0;
    let on_dest = in_contact(&ctx, theme_e, dest_e);
    let on_ground = in_contact(&ctx, theme_e, ground_e);
    let still = velocity.linear.length() < s.scene.settle.linear_threshold
        && velocity.angular.length() < s.scene.settle.angular_threshold;
    if !cycle.flight.settles(s, on_dest, on_ground, still) && !lost {
        return;
    }
    let flight = cycle.flight;
    // The middle of the theme's box, not its origin, must be above the top: a mesh's
    // origin may lie anywhere (for the centred shapes the two are the same number).
    let middle_y = transform.translation.y + middle(&s.theme.shape, transform.rotation).y;
    let stacked = on_dest && !on_ground && !lost && middle_y > dest_top(s);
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
    let after = if stacked { 2 } else { 1 };
    let r = s.scene.reward.reward(crate::scene::StackChange {
        before: cycle.height,
        after,
        objects: 2,
        attempt,
        max_attempts,
        touched: flight.touched_dest,
    });
    cycle.height = after;
    cycle.cum_reward += r;
    let (record, obs) = attempt_record(s, &cycle, transform, stacked, r);
    let done = (stacked && !s.scene.use_all_attempts) || attempt >= max_attempts;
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
    }));
}
