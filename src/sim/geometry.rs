//! Geometry the attempt cycle needs: the action-to-offset map, tilt, the release jitter's
//! direction and a shape's collider as triangles. A shape's own extents live with the
//! shapes (`objects::extent`), re-exported here for the cycle's code.

use bevy::math::{Quat, Vec3};

pub use crate::objects::extent::{aabb, axis_vector, local_aabb, support};
use crate::objects::{Axis, Shape};

/// Horizontal offset (x, z) of the theme from the destination's centre, metres, for one action.
///
/// One action unit moves the theme by `width_per_unit` destination widths; the optimum is centred.
pub fn action_to_offset(
    action: [f32; 2],
    optimum: [f32; 2],
    dest_width: f32,
    width_per_unit: f32,
) -> [f32; 2] {
    [
        dest_width * width_per_unit * (action[0] - optimum[0]),
        dest_width * width_per_unit * (action[1] - optimum[1]),
    ]
}

/// The action whose offset is `offset` (x, z in metres from the destination's centre): the
/// inverse of [`action_to_offset`], for a click in the scene.
pub fn offset_to_action(
    offset: [f32; 2],
    optimum: [f32; 2],
    dest_width: f32,
    width_per_unit: f32,
) -> [f32; 2] {
    let per_unit = dest_width * width_per_unit;
    [
        optimum[0] + offset[0] / per_unit,
        optimum[1] + offset[1] / per_unit,
    ]
}

/// Angle (radians) between world up and the object's up axis.
pub fn tilt(rot: Quat) -> f32 {
    // atan2 rather than acos: acos of a cosine near 1 loses the small angles in f32.
    let up = rot * Vec3::Y;
    up.cross(Vec3::Y).length().atan2(up.dot(Vec3::Y))
}

/// An axis within this angle (radians, about 3 degrees) of vertical counts as vertical for
/// the jitter rule: a cylinder that settled a hair off upright is still upright.
pub const VERTICAL_AXIS_TOLERANCE: f32 = 0.05;

/// Direction of the release jitter, horizontal and of unit length.
///
/// With exactly one axis of rotational symmetry the push is perpendicular to it (the world
/// axis crossed with world up), so a lying cylinder is made to roll; when that is degenerate
/// (the axis is vertical) or the object has any other symmetry, `random_angle` picks it.
pub fn jitter_direction(rotat_sym: &[Axis], rot: Quat, random_angle: f32) -> Vec3 {
    jitter_direction_with(rotat_sym, rot, random_angle, None)
}

/// As [`jitter_direction`]; an object whose one symmetry axis stands vertical is pushed
/// along `vertical` (normalised, horizontal part) when given, else randomly.
pub fn jitter_direction_with(
    rotat_sym: &[Axis],
    rot: Quat,
    random_angle: f32,
    vertical: Option<Vec3>,
) -> Vec3 {
    if let [axis] = rotat_sym {
        let dir = (rot * axis_vector(*axis)).cross(Vec3::Y);
        let horizontal = Vec3::new(dir.x, 0.0, dir.z);
        if horizontal.length() > VERTICAL_AXIS_TOLERANCE.sin() {
            return horizontal.normalize();
        }
        if let Some(v) = vertical.map(|v| Vec3::new(v.x, 0.0, v.z))
            && v.length() > 0.0
        {
            return v.normalize();
        }
    }
    Vec3::new(random_angle.cos(), 0.0, random_angle.sin())
}

/// A triangle mesh of the shape's collider (object frame, metres): vertices and
/// counter-clockwise triangles, for drawing any shape the same way physics sees it (a
/// mesh as its own triangles, which its convex parts approximate).
pub fn trimesh(shape: &Shape) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    if let Shape::Mesh { data, .. } = shape {
        // A mesh is drawn as itself; physics sees its convex parts.
        return (data.vertices.clone(), data.triangles.clone());
    }
    let collider = super::collider(shape);
    let raw = &collider.raw;
    if let Some(c) = raw.as_compound() {
        // A hull that fell back to its box, offset: the parts' meshes, each moved.
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for (pose, part) in c.shapes() {
            let (v, t) = part_trimesh(part.as_ref());
            let base = vertices.len() as u32;
            vertices.extend(v.into_iter().map(|p| {
                let q = pose.transform_point(Vec3::from_array(p));
                [q.x, q.y, q.z]
            }));
            triangles.extend(
                t.into_iter()
                    .map(|[a, b, c]| [a + base, b + base, c + base]),
            );
        }
        return (vertices, triangles);
    }
    part_trimesh(raw.as_ref())
}

/// The triangles of one convex collider shape.
fn part_trimesh(raw: &dyn bevy_rapier3d::parry::shape::Shape) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    const SUBDIV: u32 = 32;
    let (vertices, triangles) = if let Some(s) = raw.as_cuboid() {
        s.to_trimesh()
    } else if let Some(s) = raw.as_ball() {
        s.to_trimesh(SUBDIV / 2, SUBDIV)
    } else if let Some(s) = raw.as_capsule() {
        s.to_trimesh(SUBDIV / 2, SUBDIV)
    } else if let Some(s) = raw.as_cylinder() {
        s.to_trimesh(SUBDIV)
    } else if let Some(s) = raw.as_cone() {
        s.to_trimesh(SUBDIV)
    } else if let Some(s) = raw.as_convex_polyhedron() {
        s.to_trimesh()
    } else {
        (Vec::new(), Vec::new())
    };
    let vertices = vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    (vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    /// Within 0.1 mm: the support of a rotated round shape loses precision near its poles.
    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-4
    }

    #[test]
    fn a_click_maps_back_to_the_action_that_aims_there() {
        // 0.1 m destination, 0.01 widths per unit: 1 mm per action unit.
        let off = action_to_offset([620.0, 410.0], [500.0, 500.0], 0.1, 0.01);
        assert!(close(off[0], 0.12) && close(off[1], -0.09), "{off:?}");
        let back = offset_to_action(off, [500.0, 500.0], 0.1, 0.01);
        assert!((back[0] - 620.0).abs() < 1e-3 && (back[1] - 410.0).abs() < 1e-3);
    }

    #[test]
    fn every_shape_has_a_closed_mesh_of_its_collider() {
        let shapes = [
            Shape::Cuboid {
                size: [0.1, 0.2, 0.3],
            },
            Shape::Ball { diameter: 0.1 },
            Shape::Cylinder {
                diameter: 0.1,
                height: 0.2,
            },
            Shape::Capsule {
                diameter: 0.1,
                length: 0.3,
            },
            Shape::Cone {
                diameter: 0.1,
                height: 0.2,
            },
            Shape::ConvexHull {
                points: vec![
                    [0.0, 0.0, 0.0],
                    [0.1, 0.0, 0.0],
                    [0.0, 0.1, 0.0],
                    [0.0, 0.0, 0.1],
                ],
            },
        ];
        for shape in shapes {
            let (v, t) = trimesh(&shape);
            assert!(v.len() >= 4 && t.len() >= 4, "{shape:?}");
            assert!(t.iter().flatten().all(|&i| (i as usize) < v.len()));
            // The mesh spans the shape's box.
            let (lo, hi) = local_aabb(&shape);
            let max_y = v.iter().map(|p| p[1]).fold(f32::MIN, f32::max);
            let min_y = v.iter().map(|p| p[1]).fold(f32::MAX, f32::min);
            assert!(
                close(max_y, hi.y) && close(min_y, lo.y),
                "{shape:?}: {min_y}..{max_y}"
            );
        }
    }

    #[test]
    fn optimum_action_is_centred_and_one_unit_is_one_percent_of_the_width() {
        assert_eq!(
            action_to_offset([500.0, 500.0], [500.0, 500.0], 0.1, 0.01),
            [0.0, 0.0]
        );
        let [x, z] = action_to_offset([501.0, 400.0], [500.0, 500.0], 0.1, 0.01);
        assert!(close(x, 0.001) && close(z, -0.1), "100 units are one width");
        let [x, z] = action_to_offset([750.0, 750.0], [750.0, 750.0], 0.1, 0.01);
        assert!(close(x, 0.0) && close(z, 0.0));
        let [x, _] = action_to_offset([0.0, 0.0], [500.0, 500.0], 0.1, 0.01);
        assert!(close(x, -0.5), "action 0 is five widths left");
    }

    #[test]
    fn rotated_extents_match_the_shapes() {
        let cube = Shape::Cuboid {
            size: [0.1, 0.1, 0.1],
        };
        let (lo, hi) = aabb(&cube, Quat::from_rotation_z(std::f32::consts::FRAC_PI_4));
        assert!(close(hi.y, 0.05 * 2f32.sqrt()) && close(lo.y, -0.05 * 2f32.sqrt()));
        assert!(close(hi.z, 0.05));
        let cyl = Shape::Cylinder {
            diameter: 0.1,
            height: 0.2,
        };
        let (lo, hi) = aabb(&cyl, Quat::from_rotation_x(FRAC_PI_2));
        assert!(close(lo.y, -0.05) && close(hi.z, 0.1) && close(hi.x, 0.05));
        let capsule = Shape::Capsule {
            diameter: 0.05,
            length: 0.1,
        };
        assert!(close(local_aabb(&capsule).1.y, 0.05) && close(local_aabb(&capsule).1.x, 0.025));
        let cone = Shape::Cone {
            diameter: 0.1,
            height: 0.1,
        };
        assert!(close(local_aabb(&cone).1.y, 0.05) && close(local_aabb(&cone).0.y, -0.05));
    }

    #[test]
    fn one_symmetry_axis_pushes_perpendicular_to_it() {
        // A cylinder lying along world X is pushed along Z, whatever the random angle.
        let lying = Quat::from_rotation_z(FRAC_PI_2);
        let d = jitter_direction(&[Axis::Y], lying, 1.0);
        assert!(close(d.x, 0.0) && close(d.y, 0.0) && close(d.z.abs(), 1.0));
        // Upright, or a hair off it: the axis is vertical, so the random angle decides.
        let d = jitter_direction(&[Axis::Y], Quat::IDENTITY, FRAC_PI_2);
        assert!(close(d.x, 0.0) && close(d.z, 1.0));
        let d = jitter_direction(&[Axis::Y], Quat::from_rotation_x(0.01), FRAC_PI_2);
        assert!(close(d.x, 0.0) && close(d.z, 1.0));
        // Tilted beyond the tolerance: perpendicular to the axis again (axis leans to -z, push along x).
        let d = jitter_direction(&[Axis::Y], Quat::from_rotation_x(0.2), FRAC_PI_2);
        assert!(close(d.x.abs(), 1.0) && close(d.z, 0.0));
    }

    #[test]
    fn full_symmetry_pushes_in_the_random_horizontal_direction() {
        let d = jitter_direction(
            &[Axis::X, Axis::Y, Axis::Z],
            Quat::from_rotation_z(0.3),
            0.0,
        );
        assert!(close(d.x, 1.0) && close(d.y, 0.0) && close(d.z, 0.0));
        let d = jitter_direction(&[], Quat::IDENTITY, std::f32::consts::PI);
        assert!(close(d.x, -1.0));
    }

    #[test]
    fn tilt_is_zero_upright_and_a_right_angle_on_the_side() {
        assert!(close(tilt(Quat::IDENTITY), 0.0));
        assert!(close(tilt(Quat::from_rotation_x(FRAC_PI_2)), FRAC_PI_2));
        assert!(
            (tilt(Quat::from_rotation_z(0.0003)) - 0.0003).abs() < 1e-6,
            "small tilts survive"
        );
    }
}
