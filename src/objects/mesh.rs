//! Shapes that are built rather than given: an ellipsoid (or egg) as a hull of sampled
//! points, and a triangle mesh read from an OBJ file beside the object file, split into
//! convex parts with rapier's VHACD so that a concave object (a banana) collides as itself.

use std::path::Path;

use bevy_rapier3d::parry::transformation::vhacd::{VHACD, VHACDParameters};
use bevy_rapier3d::parry::transformation::voxelization::FillMode;
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Rings (pole to pole) and points per ring of an ellipsoid's hull.
const RINGS: usize = 8;
const SEGMENTS: usize = 12;

/// Points on an ellipsoid of full extents `size`, its upper half narrowed by `taper`
/// (0: an ellipsoid; 0.2: an egg whose top is a fifth narrower at its widest), in the
/// object's frame. The collider is their convex hull, and the mesh drawn is that hull.
pub fn ellipsoid_points(size: [f32; 3], taper: f32) -> Vec<[f32; 3]> {
    use std::f32::consts::{PI, TAU};
    let mut points = vec![[0.0, -size[1] / 2.0, 0.0], [0.0, size[1] / 2.0, 0.0]];
    for ring in 1..RINGS {
        let polar = PI * ring as f32 / RINGS as f32;
        let y = -polar.cos();
        let narrow = 1.0 - taper * y.max(0.0);
        let radial = polar.sin() * narrow;
        for seg in 0..SEGMENTS {
            let a = TAU * seg as f32 / SEGMENTS as f32;
            points.push([
                size[0] / 2.0 * radial * a.cos(),
                size[1] / 2.0 * y,
                size[2] / 2.0 * radial * a.sin(),
            ]);
        }
    }
    points
}

/// How a mesh is split into convex parts (VHACD's parameters; BabyVW's Unity used its
/// own VHACD build with the same meaning).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Decomposition {
    /// Voxels along the mesh's longest side (more: a closer fit, slower to load).
    pub resolution: u32,
    /// Largest concavity a part may keep, as a fraction of the mesh's size.
    pub concavity: f32,
    /// The parts VHACD splits toward (a hint, not a limit: it splits in halves, so the
    /// banana's 3 gives 4).
    pub max_parts: u32,
}

impl Default for Decomposition {
    fn default() -> Self {
        Self {
            resolution: 64,
            concavity: 0.01,
            max_parts: 16,
        }
    }
}

/// A mesh as loaded: its triangles (drawn by the window and recordings) and the convex
/// parts physics uses. Filled in when the object file is read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshData {
    /// Vertices, object frame, metres.
    pub vertices: Vec<[f32; 3]>,
    /// Counter-clockwise triangles indexing `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// The vertices of each convex part.
    pub parts: Vec<Vec<[f32; 3]>>,
}

/// Reads the OBJ file `file` (relative to the object file `object_path`), scales it by
/// `scale` and splits it into convex parts.
pub fn load_mesh(
    object_path: &Path,
    file: &str,
    scale: f32,
    decomposition: &Decomposition,
) -> Result<MeshData, ConfigError> {
    let path = object_path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(file);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&path, &options).map_err(|e| {
        ConfigError::invalid(
            object_path,
            "shape.file",
            format!("{}: {e}", path.display()),
        )
    })?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for model in &models {
        let base = vertices.len() as u32;
        let m = &model.mesh;
        vertices.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| [p[0] * scale, p[1] * scale, p[2] * scale]),
        );
        triangles.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [base + t[0], base + t[1], base + t[2]]),
        );
    }
    let bad = |problem: String| ConfigError::invalid(object_path, "shape.file", problem);
    if triangles.is_empty() || vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err(bad(format!(
            "{}: needs at least one triangle and finite vertices",
            path.display()
        )));
    }
    if let Some(problem) = not_a_solid(&vertices, &triangles) {
        return Err(bad(format!("{}: {problem}", path.display())));
    }
    // parry's VHACD asserts on input it cannot split; a closed solid should never reach
    // that, and if one does it is this file's error, not a crash.
    let parts = std::panic::catch_unwind(|| convex_parts(&vertices, &triangles, decomposition))
        .unwrap_or_default();
    if parts.is_empty() {
        return Err(bad(format!(
            "{}: VHACD found no convex part",
            path.display()
        )));
    }
    Ok(MeshData {
        vertices,
        triangles,
        parts,
    })
}

/// Why the triangles do not bound a solid, if they do not: every edge must be shared by
/// exactly two triangles, running opposite ways, and the enclosed volume be positive (the
/// triangles counter-clockwise seen from outside).
fn not_a_solid(vertices: &[[f32; 3]], triangles: &[[u32; 3]]) -> Option<String> {
    use std::collections::HashMap;
    let n = vertices.len() as u32;
    if let Some(t) = triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
        return Some(format!(
            "a triangle {t:?} names a vertex past the {n} there are"
        ));
    }
    let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
    for [a, b, c] in triangles {
        for (p, q) in [(a, b), (b, c), (c, a)] {
            let (key, dir) = if p < q { ((*p, *q), 1) } else { ((*q, *p), -1) };
            *edges.entry(key).or_default() += dir;
        }
    }
    if edges.values().any(|&d| d != 0) {
        return Some("the mesh is not closed (or its triangles turn different ways)".to_owned());
    }
    let at = |i: u32| bevy::math::Vec3::from_array(vertices[i as usize]);
    let volume: f32 = triangles
        .iter()
        .map(|&[a, b, c]| at(a).dot(at(b).cross(at(c))) / 6.0)
        .sum();
    (volume <= 0.0).then(|| {
        format!("the mesh encloses volume {volume}: its triangles must turn counter-clockwise seen from outside")
    })
}

/// The mesh split into convex parts, each as its vertices (VHACD on the mesh's voxels,
/// each part's hull taken over the mesh's own triangles).
fn convex_parts(
    vertices: &[[f32; 3]],
    triangles: &[[u32; 3]],
    d: &Decomposition,
) -> Vec<Vec<[f32; 3]>> {
    let params = VHACDParameters {
        resolution: d.resolution,
        concavity: d.concavity,
        max_convex_hulls: d.max_parts,
        fill_mode: FillMode::FloodFill {
            detect_cavities: false,
        },
        ..Default::default()
    };
    let points: Vec<bevy::math::Vec3> = vertices
        .iter()
        .map(|v| bevy::math::Vec3::from_array(*v))
        .collect();
    VHACD::decompose(&params, &points, triangles, true)
        .compute_exact_convex_hulls(&points, triangles)
        .into_iter()
        .filter(|(p, _)| p.len() >= 4)
        .map(|(p, _)| p.iter().map(|v| v.to_array()).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ellipsoid_spans_its_size_and_a_taper_narrows_only_its_top() {
        let pts = ellipsoid_points([0.06, 0.08, 0.04], 0.0);
        let max = |i: usize| pts.iter().map(|p| p[i]).fold(f32::MIN, f32::max);
        assert!((max(1) - 0.04).abs() < 1e-6);
        assert!((max(0) - 0.03).abs() < 1e-3 && (max(2) - 0.02).abs() < 1e-3);
        let egg = ellipsoid_points([0.06, 0.08, 0.06], 0.2);
        // A ring at height y above the middle is (1 - taper y / (h/2)) as wide as the ring
        // as far below it.
        let width_at = |y: f32| {
            egg.iter()
                .filter(|p| (p[1] - y).abs() < 1e-6)
                .map(|p| p[0].hypot(p[2]))
                .fold(0.0, f32::max)
        };
        let upper: Vec<f32> = egg
            .iter()
            .map(|p| p[1])
            .filter(|y| *y > 1e-6 && *y < 0.0399)
            .collect();
        assert!(!upper.is_empty());
        for y in upper {
            let ratio = width_at(y) / width_at(-y);
            assert!(
                (ratio - (1.0 - 0.2 * y / 0.04)).abs() < 1e-4,
                "at {y}: {ratio}"
            );
        }
    }
}
