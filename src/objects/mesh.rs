//! Shapes that are built rather than given: an ellipsoid (or egg) as a hull of sampled
//! points, and a triangle mesh read from an OBJ file beside the object file, split into
//! convex parts with rapier's VHACD so that a concave object (a banana) collides as itself.

use std::path::Path;

use bevy_rapier3d::parry::transformation::vhacd::{VHACD, VHACDParameters};
use bevy_rapier3d::parry::transformation::voxelization::FillMode;
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::limits;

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

impl Decomposition {
    /// Checks each parameter against its range ([`crate::limits`]).
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let field = |name: &str| format!("shape.decomposition.{name}");
        limits::VHACD_RESOLUTION.check(path, &field("resolution"), self.resolution)?;
        limits::VHACD_CONCAVITY.check(path, &field("concavity"), self.concavity)?;
        limits::VHACD_MAX_PARTS.check(path, &field("max_parts"), self.max_parts)?;
        Ok(())
    }

    /// Refuses a voxel grid for a mesh of extents `size` that would take more than
    /// [`limits::MAX_VOXEL_BYTES`], before VHACD allocates it.
    fn check_memory(&self, path: &Path, size: [f32; 3]) -> Result<(), ConfigError> {
        let cells = limits::voxel_cells(size, self.resolution);
        let bytes = cells.saturating_mul(limits::VOXEL_CELL_BYTES);
        if bytes <= limits::MAX_VOXEL_BYTES {
            return Ok(());
        }
        let mib = |b: u64| b / (1024 * 1024);
        Err(ConfigError::invalid(
            path,
            "shape.decomposition.resolution",
            format!(
                "{} needs a voxel grid of {cells} cells, about {} MiB, more than the {} MiB allowed (lower the resolution)",
                self.resolution,
                mib(bytes),
                mib(limits::MAX_VOXEL_BYTES)
            ),
        ))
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
/// `scale` and splits it into convex parts. The file, its vertex and triangle counts and
/// the voxel grid VHACD would build are bounded ([`crate::limits`]).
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
    let bad = |problem: String| {
        ConfigError::invalid(
            object_path,
            "shape.file",
            format!("{}: {problem}", path.display()),
        )
    };
    let (vertices, triangles) = read_obj(&path, scale).map_err(bad)?;
    check_counts(object_path, &vertices, &triangles)?;
    if triangles.is_empty() || vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err(bad(
            "needs at least one triangle and finite vertices".to_owned()
        ));
    }
    if let Some(problem) = not_a_solid(&vertices, &triangles) {
        return Err(bad(problem));
    }
    decomposition.check_memory(object_path, extents(&vertices))?;
    // parry's VHACD asserts on input it cannot split; a closed solid should never reach
    // that, and if one does it is this file's error, not a crash.
    let parts = std::panic::catch_unwind(|| convex_parts(&vertices, &triangles, decomposition))
        .unwrap_or_default();
    if parts.is_empty() {
        return Err(bad("VHACD found no convex part".to_owned()));
    }
    Ok(MeshData {
        vertices,
        triangles,
        parts,
    })
}

/// A mesh's vertices and triangles (indices into the vertices).
type ObjMesh = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// Vertices (scaled by `scale`) and triangles of the OBJ file at `path`, read through
/// [`limits::read_bounded`]; the error is the problem, without the path.
fn read_obj(path: &Path, scale: f32) -> Result<ObjMesh, String> {
    let limit = |e: limits::LimitError| {
        let text = e.to_string();
        let prefix = format!("{}: ", path.display());
        text.strip_prefix(&prefix)
            .map_or(text.clone(), str::to_owned)
    };
    let bytes = limits::read_bounded(path, limits::MAX_OBJ_BYTES, "OBJ file").map_err(limit)?;
    limits::check_lines(path, &bytes, limits::MAX_LINE_BYTES).map_err(limit)?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    // Materials are not used: an `mtllib` line reads nothing.
    let (models, _) = tobj::load_obj_buf(&mut bytes.as_slice(), &options, |_| {
        Ok((Vec::new(), Default::default()))
    })
    .map_err(|e| e.to_string())?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for model in &models {
        let base = u32::try_from(vertices.len()).map_err(|_| "too many vertices".to_owned())?;
        let m = &model.mesh;
        vertices.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| [p[0] * scale, p[1] * scale, p[2] * scale]),
        );
        for t in m.indices.chunks_exact(3) {
            let at = |i: u32| {
                base.checked_add(i)
                    .ok_or_else(|| "a face index overflows".to_owned())
            };
            triangles.push([at(t[0])?, at(t[1])?, at(t[2])?]);
        }
    }
    Ok((vertices, triangles))
}

/// Refuses a mesh with more vertices or triangles than [`limits`] allows.
fn check_counts(
    path: &Path,
    vertices: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), ConfigError> {
    let why = "a tabletop object needs no finer mesh";
    let max = |n: usize| n as f64;
    limits::check_range(
        path,
        "shape.file (vertices)",
        vertices.len(),
        0.0,
        max(limits::MAX_MESH_VERTICES),
        why,
    )?;
    limits::check_range(
        path,
        "shape.file (triangles)",
        triangles.len(),
        0.0,
        max(limits::MAX_MESH_TRIANGLES),
        why,
    )?;
    Ok(())
}

/// The extents (x, y, z) of `vertices`' bounding box.
fn extents(vertices: &[[f32; 3]]) -> [f32; 3] {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in vertices {
        for i in 0..3 {
            lo[i] = lo[i].min(v[i]);
            hi[i] = hi[i].max(v[i]);
        }
    }
    std::array::from_fn(|i| (hi[i] - lo[i]).max(0.0))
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
