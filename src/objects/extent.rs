//! A shape's extents: its support function, bounding boxes and axes, in its own frame or
//! rotated. Object files are checked with them (a shape must have a size) and the attempt
//! cycle places and judges objects with them.

use bevy::math::{Quat, Vec3};

use super::{Axis, Shape};

/// The furthest extent of `shape`, rotated by `rot`, along the unit direction `dir`
/// (the support function, relative to the body origin).
pub fn support(shape: &Shape, rot: Quat, dir: Vec3) -> f32 {
    let local = rot.inverse() * dir;
    match shape {
        Shape::Cuboid { size } => {
            0.5 * (size[0] * local.x.abs() + size[1] * local.y.abs() + size[2] * local.z.abs())
        }
        Shape::Ball { diameter } => 0.5 * diameter,
        Shape::Cylinder { diameter, height } => {
            let radial = (1.0 - local.y * local.y).max(0.0).sqrt();
            0.5 * height * local.y.abs() + 0.5 * diameter * radial
        }
        Shape::Capsule { diameter, length } => {
            0.5 * (length - diameter) * local.y.abs() + 0.5 * diameter
        }
        Shape::Cone { diameter, height } => {
            let radial = (1.0 - local.y * local.y).max(0.0).sqrt();
            let apex = 0.5 * height * local.y;
            let base = -0.5 * height * local.y + 0.5 * diameter * radial;
            apex.max(base)
        }
        Shape::ConvexHull { points } => furthest(points, local),
        Shape::Ellipsoid { size, taper } => {
            furthest(&super::mesh::ellipsoid_points(*size, *taper), local)
        }
        Shape::Mesh { data, .. } => furthest(&data.vertices, local),
    }
}

/// The largest projection of `points` on `dir`.
fn furthest(points: &[[f32; 3]], dir: Vec3) -> f32 {
    points
        .iter()
        .map(|p| Vec3::from_array(*p).dot(dir))
        .fold(f32::NEG_INFINITY, f32::max)
}

/// World-aligned bounding box (min, max corners) of `shape` rotated by `rot`, relative to its origin.
pub fn aabb(shape: &Shape, rot: Quat) -> (Vec3, Vec3) {
    let axes = [Vec3::X, Vec3::Y, Vec3::Z];
    let hi = axes.map(|a| support(shape, rot, a));
    let lo = axes.map(|a| -support(shape, rot, -a));
    (Vec3::from_array(lo), Vec3::from_array(hi))
}

/// Bounding box of the shape in its own frame.
pub fn local_aabb(shape: &Shape) -> (Vec3, Vec3) {
    aabb(shape, Quat::IDENTITY)
}

/// The body axis as a unit vector in the object's frame.
pub fn axis_vector(axis: Axis) -> Vec3 {
    match axis {
        Axis::X => Vec3::X,
        Axis::Y => Vec3::Y,
        Axis::Z => Vec3::Z,
    }
}
