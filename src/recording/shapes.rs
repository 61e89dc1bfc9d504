//! Objects, poses, tensors and embeddings as rerun archetypes.

use super::rerun;
use super::warn::logged;
use bevy::prelude::{Quat, Transform, Vec3};
use rerun::RecordingStream;

use crate::novelty::experiment::{EmbeddingRow, RepReport};
use crate::objects::{ObjectDef, Shape};

fn rgba(c: [f32; 3]) -> rerun::Rgba32 {
    let u = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    rerun::Rgba32::from_rgb(u(c[0]), u(c[1]), u(c[2]))
}

fn v3(v: Vec3) -> [f32; 3] {
    [v.x, v.y, v.z]
}

fn quat(q: Quat) -> rerun::Quaternion {
    rerun::Quaternion::from_xyzw([q.x, q.y, q.z, q.w])
}

/// A pose as a rerun transform.
pub(super) fn transform(t: &Transform) -> rerun::Transform3D {
    rerun::Transform3D::from_translation_rotation(v3(t.translation), quat(t.rotation))
}

/// Poses as transform columns, one row each (for `send_columns`).
pub(super) fn pose_columns<'a>(
    poses: impl Iterator<Item = &'a Transform> + Clone,
) -> Result<impl Iterator<Item = rerun::SerializedComponentColumn>, rerun::SerializationError> {
    rerun::Transform3D::update_fields()
        .with_many_translation(poses.clone().map(|p| v3(p.translation)))
        .with_many_quaternion(poses.map(|p| quat(p.rotation)))
        .columns_of_unit_batches()
}

/// Logs an object's shape at `path` (in its own frame) in its colour: boxes, ellipsoids and
/// capsules as rerun's primitives, everything else as a triangle mesh of its collider.
fn log_shape(rec: &RecordingStream, path: &str, def: &ObjectDef) {
    let colour = rgba(def.colour);
    logged(match &def.shape {
        Shape::Cuboid { size } => rec.log(
            path,
            &rerun::Boxes3D::from_half_sizes([[size[0] / 2.0, size[1] / 2.0, size[2] / 2.0]])
                .with_colors([colour])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Ball { diameter } => rec.log(
            path,
            &rerun::Ellipsoids3D::from_half_sizes([[diameter / 2.0; 3]])
                .with_colors([colour])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Capsule { diameter, length } => {
            // rerun's capsule runs from its origin along +Z; ours is centred along Y.
            let body = length - diameter;
            let z_to_y = Quat::from_rotation_arc(Vec3::Z, Vec3::Y);
            rec.log(
                path,
                &rerun::Capsules3D::from_lengths_and_radii([body], [diameter / 2.0])
                    .with_translations([[0.0, -body / 2.0, 0.0]])
                    .with_quaternions([quat(z_to_y)])
                    .with_colors([colour])
                    .with_fill_mode(rerun::FillMode::Solid),
            )
        }
        Shape::Cylinder { .. }
        | Shape::Cone { .. }
        | Shape::ConvexHull { .. }
        | Shape::Ellipsoid { .. }
        | Shape::Mesh { .. } => {
            let (vertices, triangles) = crate::sim::geometry::trimesh(&def.shape);
            rec.log(
                path,
                &rerun::Mesh3D::new(vertices)
                    .with_triangle_indices(triangles)
                    .with_albedo_factor(colour),
            )
        }
    });
}

/// Logs the ground, the destination (with its pose) and the theme's shape.
pub(super) fn log_world(
    rec: &RecordingStream,
    destination: &ObjectDef,
    theme: &ObjectDef,
    destination_pose: &Transform,
) {
    logged(rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Y_UP()));
    logged(
        rec.log(
            "world/ground",
            &rerun::Boxes3D::from_centers_and_half_sizes(
                [[0.0, -0.005, 0.0]],
                [[0.45, 0.005, 0.3]],
            )
            .with_colors([rerun::Rgba32::from_rgb(150, 150, 140)])
            .with_fill_mode(rerun::FillMode::Solid),
        ),
    );
    logged(rec.log("world/destination", &transform(destination_pose)));
    log_shape(rec, "world/destination", destination);
    log_shape(rec, "world/theme", theme);
    logged(
        rec.log_static(
            "world/target",
            &rerun::Points3D::update_fields()
                .with_radii([0.006])
                .with_colors([rerun::Rgba32::from_rgb(255, 220, 0)]),
        ),
    );
    logged(rec.log_static(
        "world/jitter",
        &rerun::Arrows3D::update_fields().with_colors([rerun::Rgba32::from_rgb(255, 60, 200)]),
    ));
}

/// Replaces the theme's shape from simulated second `sim` and attempt `attempt` on (its
/// pose is logged again in the same step).
pub(super) fn log_theme(rec: &RecordingStream, theme: &ObjectDef, sim: f64, attempt: i64) {
    rec.reset_time();
    rec.set_duration_secs("sim_time", sim);
    rec.set_time_sequence("attempt", attempt);
    logged(rec.log("world/theme", &rerun::Clear::flat()));
    log_shape(rec, "world/theme", theme);
}

/// A 2-D tensor with named dimensions.
pub(super) fn tensor(shape: Vec<u64>, values: Vec<f32>, dims: [&str; 2]) -> rerun::Tensor {
    let data = rerun::TensorData::new(shape, rerun::TensorBuffer::F32(values.into()));
    rerun::Tensor::new(data).with_dim_names(dims)
}

/// A colour per class index, distinct for the first ten.
fn palette(i: usize) -> rerun::Rgba32 {
    const C: [[u8; 3]; 10] = [
        [230, 85, 13],
        [49, 130, 189],
        [49, 163, 84],
        [117, 107, 177],
        [222, 45, 38],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ];
    let [r, g, b] = C[i % C.len()];
    rerun::Rgba32::from_rgb(r, g, b)
}

/// Class ids (dataset object index), labels and colours of a dataset's objects.
pub(super) fn annotations(names: &[String]) -> rerun::AnnotationContext {
    rerun::AnnotationContext::new(
        names
            .iter()
            .enumerate()
            .map(|(i, n)| rerun::ClassDescription::from((i as u16, n.as_str(), palette(i)))),
    )
}

/// A repetition's embeddings (3 PCA components) as points, coloured and labelled by class:
/// known classes large, candidates small.
pub(super) fn embedding_points(r: &RepReport<'_>, xyz: &[f32]) -> rerun::Points3D {
    points_of(r.embeddings, &r.objects, &r.classes, xyz)
}

/// `embeddings` (their 3 PCA components `xyz`) as points coloured and labelled by object
/// (`objects` names them): those of `known` large, the others small.
pub(super) fn points_of(
    embeddings: &[EmbeddingRow],
    objects: &[String],
    known: &[String],
    xyz: &[f32],
) -> rerun::Points3D {
    let positions: Vec<[f32; 3]> = xyz.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    let big = |o: usize| known.contains(&objects[o]);
    rerun::Points3D::new(positions)
        .with_class_ids(embeddings.iter().map(|e| e.object as u16))
        .with_radii(
            embeddings
                .iter()
                .map(|e| if big(e.object) { 0.08 } else { 0.04 }),
        )
        .with_labels(
            embeddings
                .iter()
                .map(|e| format!("{} ep {}", objects[e.object], e.episode)),
        )
        .with_show_labels(false)
}
