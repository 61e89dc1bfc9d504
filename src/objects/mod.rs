//! Object definitions: VoxML-like semantics, geometry and physics material, one RON file each.
//!
//! An object file lives in `assets/objects/<name>.ron`. Nothing in the code names a particular
//! object: a scene lists the objects it uses by name and they are looked up here.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::limits;

pub mod extent;
pub mod mesh;

pub use mesh::{Decomposition, MeshData};

/// A body axis, as VoxML names the axes of rotational symmetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Axis {
    X,
    Y,
    Z,
}

/// A reflectional symmetry plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Plane {
    XY,
    XZ,
    YZ,
}

/// VoxML concavity of the object's surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Concavity {
    Flat,
    Convex,
    Concave,
}

/// How the object may be handled by an agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Embodiment {
    /// Whether an agent can pick the object up.
    pub movable: bool,
}

/// The collision shape, in the object's own frame (its up axis is local +Y), sizes in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// A box with full edge lengths `size` (x, y, z).
    Cuboid { size: [f32; 3] },
    /// A sphere.
    Ball { diameter: f32 },
    /// A cylinder standing along local Y.
    Cylinder { diameter: f32, height: f32 },
    /// A capsule along local Y; `length` is the whole length, caps included.
    Capsule { diameter: f32, length: f32 },
    /// A cone along local Y, apex up.
    Cone { diameter: f32, height: f32 },
    /// The convex hull of these points (object frame, metres).
    ConvexHull { points: Vec<[f32; 3]> },
    /// An ellipsoid of full extents `size`; `taper` in [0, 1) narrows its upper half
    /// (an egg). Physics and drawing use the hull of points on its surface.
    Ellipsoid {
        size: [f32; 3],
        #[serde(default)]
        taper: f32,
    },
    /// A triangle mesh from the OBJ file `file` (beside the object file), scaled by
    /// `scale`; physics uses its convex parts (VHACD, with `decomposition`'s parameters),
    /// the window and recordings draw the mesh itself.
    Mesh {
        file: String,
        #[serde(default = "unit_scale")]
        scale: f32,
        #[serde(default)]
        decomposition: Decomposition,
        /// Read from `file` when the object file is loaded.
        #[serde(skip)]
        data: MeshData,
    },
}

fn unit_scale() -> f32 {
    1.0
}

impl std::fmt::Display for Shape {
    /// A one-line description in metres (a mesh by its file and parts, not its triangles).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Shape::Cuboid { size: [x, y, z] } => write!(f, "box {x} x {y} x {z}"),
            Shape::Ball { diameter } => write!(f, "ball {diameter} across"),
            Shape::Cylinder { diameter, height } => {
                write!(f, "cylinder {diameter} across, {height} tall")
            }
            Shape::Capsule { diameter, length } => {
                write!(f, "capsule {diameter} across, {length} long")
            }
            Shape::Cone { diameter, height } => write!(f, "cone {diameter} across, {height} tall"),
            Shape::ConvexHull { points } => write!(f, "hull of {} points", points.len()),
            Shape::Ellipsoid {
                size: [x, y, z],
                taper,
            } => write!(f, "ellipsoid {x} x {y} x {z}, taper {taper}"),
            Shape::Mesh { file, data, .. } => write!(
                f,
                "mesh {file}: {} triangles, {} convex parts",
                data.triangles.len(),
                data.parts.len()
            ),
        }
    }
}

/// Physics material of an object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// kg/m^3.
    pub density: f32,
    pub friction: f32,
    pub restitution: f32,
}

/// One object: what it is (VoxML), what it looks like (shape) and how it behaves (material).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Object", deny_unknown_fields)]
pub struct ObjectDef {
    /// The object's name (VoxML `pred`), unique among the objects.
    pub pred: String,
    /// Type id written to every record row.
    pub type_id: u32,
    /// VoxML head, e.g. `rectangular_prism`, `ellipsoid`, `cylindroid`.
    pub head: String,
    /// Axes of rotational symmetry; drives the jitter direction at release.
    pub rotat_sym: Vec<Axis>,
    /// Planes of reflectional symmetry.
    #[serde(default)]
    pub refl_sym: Vec<Plane>,
    pub concavity: Concavity,
    #[serde(default)]
    pub habitat: Vec<String>,
    #[serde(default)]
    pub affordances: Vec<String>,
    pub embodiment: Embodiment,
    pub shape: Shape,
    pub material: Material,
    /// The class the object belongs to when judging novelty (a small cube is a cube);
    /// default: a class of its own.
    #[serde(default)]
    pub kind: Option<String>,
    /// Display colour (linear RGB, 0..1), for the window and recordings.
    #[serde(default = "default_colour")]
    pub colour: [f32; 3],
}

fn default_colour() -> [f32; 3] {
    [0.6, 0.6, 0.6]
}

impl ObjectDef {
    /// Checks every number a simulation relies on against its range ([`crate::limits`]);
    /// `path` names the file in the message. A mesh's own extents and the object's mass
    /// are checked once the mesh is read ([`load_object`]).
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        if self.pred.trim().is_empty() {
            return Err(ConfigError::invalid(
                path,
                "pred",
                "the name must not be empty",
            ));
        }
        validate_shape(&self.shape, path)?;
        self.validate_material(path)
    }

    fn validate_material(&self, path: &Path) -> Result<(), ConfigError> {
        let m = &self.material;
        limits::DENSITY.check(path, "material.density", m.density)?;
        limits::FRICTION.check(path, "material.friction", m.friction)?;
        limits::RESTITUTION.check(path, "material.restitution", m.restitution)?;
        for (c, v) in ["r", "g", "b"].iter().zip(self.colour) {
            limits::COLOUR.check(path, &format!("colour.{c}"), v)?;
        }
        Ok(())
    }

    /// Checks the object's mass (density times volume) and its extents, once its shape is
    /// complete (a mesh read).
    fn validate_mass(&self, path: &Path) -> Result<(), ConfigError> {
        let (lo, hi) = extent::local_aabb(&self.shape);
        for (axis, d) in ["x", "y", "z"].iter().zip((hi - lo).to_array()) {
            limits::SIZE_M.check(path, &format!("shape extent {axis}"), d)?;
        }
        let mass = self.material.density * self.volume();
        limits::MASS_KG.check(path, "mass (material.density x volume)", mass)?;
        Ok(())
    }

    /// Area of the object's footprint (x by z extent) standing in its own frame, m^2.
    pub fn footprint_area(&self) -> f32 {
        let (lo, hi) = extent::local_aabb(&self.shape);
        (hi.x - lo.x) * (hi.z - lo.z)
    }

    /// Volume in m^3, for reports and checks (a hull's, an ellipsoid's or a mesh's is its bounding box's, an upper bound).
    pub fn volume(&self) -> f32 {
        use std::f32::consts::PI;
        match &self.shape {
            Shape::Cuboid { size } => size[0] * size[1] * size[2],
            Shape::Ball { diameter } => PI / 6.0 * diameter.powi(3),
            Shape::Cylinder { diameter, height } => PI / 4.0 * diameter.powi(2) * height,
            Shape::Capsule { diameter, length } => {
                let r = diameter / 2.0;
                PI * r * r * (length - diameter) + 4.0 / 3.0 * PI * r.powi(3)
            }
            Shape::Cone { diameter, height } => PI / 12.0 * diameter.powi(2) * height,
            Shape::ConvexHull { .. } | Shape::Ellipsoid { .. } | Shape::Mesh { .. } => {
                let (lo, hi) = extent::local_aabb(&self.shape);
                let d = hi - lo;
                d.x * d.y * d.z
            }
        }
    }
}

/// Checks a shape's sizes and parameters against their ranges.
fn validate_shape(shape: &Shape, path: &Path) -> Result<(), ConfigError> {
    let size = |field: &str, v: f32| limits::SIZE_M.check(path, &format!("shape.{field}"), v);
    match shape {
        Shape::Cuboid { size: s } | Shape::Ellipsoid { size: s, .. } => {
            for (axis, v) in ["x", "y", "z"].iter().zip(s) {
                size(&format!("size.{axis}"), *v)?;
            }
        }
        Shape::Ball { diameter } => size("diameter", *diameter)?,
        Shape::Cylinder { diameter, height } | Shape::Cone { diameter, height } => {
            size("diameter", *diameter)?;
            size("height", *height)?;
        }
        Shape::Capsule { diameter, length } => validate_capsule(path, *diameter, *length)?,
        Shape::ConvexHull { points } => validate_hull(path, points)?,
        Shape::Mesh {
            scale,
            decomposition,
            ..
        } => {
            limits::MESH_SCALE.check(path, "shape.scale", *scale)?;
            decomposition.validate(path)?;
        }
    }
    if let Shape::Ellipsoid { taper, .. } = shape
        && !(0.0..1.0).contains(taper)
    {
        return Err(ConfigError::invalid(
            path,
            "shape.taper",
            format!("must lie in [0, 1), got {taper}"),
        ));
    }
    Ok(())
}

fn validate_capsule(path: &Path, diameter: f32, length: f32) -> Result<(), ConfigError> {
    limits::SIZE_M.check(path, "shape.diameter", diameter)?;
    limits::SIZE_M.check(path, "shape.length", length)?;
    if length < diameter {
        return Err(ConfigError::invalid(
            path,
            "shape.length",
            format!("a capsule's length ({length}) must be at least its diameter ({diameter})"),
        ));
    }
    Ok(())
}

/// A hull's points: 4 to [`limits::MAX_HULL_POINTS`], each coordinate in range (its
/// extents are checked with the object's mass).
fn validate_hull(path: &Path, points: &[[f32; 3]]) -> Result<(), ConfigError> {
    limits::check_range(
        path,
        "shape.points (count)",
        points.len(),
        4.0,
        limits::MAX_HULL_POINTS,
        "a convex hull needs at least 4 points",
    )?;
    for (i, p) in points.iter().enumerate() {
        for (axis, v) in ["x", "y", "z"].iter().zip(p) {
            limits::COORD_M.check(path, &format!("shape.points[{i}].{axis}"), *v)?;
        }
    }
    Ok(())
}

/// Reads and validates one object file.
pub fn load_object(path: &Path) -> Result<ObjectDef, ConfigError> {
    let mut def: ObjectDef = limits::read_ron(path)?;
    def.validate(path)?;
    if let Shape::Mesh {
        file,
        scale,
        decomposition,
        data,
    } = &mut def.shape
    {
        *data = mesh::load_mesh(path, file, *scale, decomposition)?;
    }
    def.validate_mass(path)?;
    Ok(def)
}

/// All objects of a directory, by name.
#[derive(Debug, Clone, Default)]
pub struct ObjectLibrary {
    /// Where the files were read from.
    pub dir: PathBuf,
    objects: BTreeMap<String, ObjectDef>,
}

impl ObjectLibrary {
    /// Loads every `*.ron` file of `dir`; a bad file or a duplicate name is an error.
    pub fn load_dir(dir: &Path) -> Result<Self, ConfigError> {
        let entries = std::fs::read_dir(dir).map_err(|e| ConfigError::io(dir, e))?;
        let mut paths = Vec::new();
        for entry in entries {
            let path = entry.map_err(|e| ConfigError::io(dir, e))?.path();
            if path.extension().is_some_and(|x| x == "ron") {
                paths.push(path);
            }
        }
        paths.sort();
        let mut objects = BTreeMap::new();
        let mut ids = BTreeMap::new();
        for path in paths {
            let def = load_object(&path)?;
            if let Some(other) = ids.insert(def.type_id, def.pred.clone()) {
                return Err(ConfigError::invalid(
                    &path,
                    "type_id",
                    format!("type id {} is already used by `{other}`", def.type_id),
                ));
            }
            if objects.contains_key(&def.pred) {
                return Err(ConfigError::invalid(
                    &path,
                    "pred",
                    format!("`{}` is defined twice", def.pred),
                ));
            }
            objects.insert(def.pred.clone(), def);
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            objects,
        })
    }

    /// The object called `name`, or an error listing the known names.
    pub fn get(&self, name: &str) -> Result<&ObjectDef, ConfigError> {
        self.objects
            .get(name)
            .ok_or_else(|| ConfigError::UnknownObject {
                name: name.to_owned(),
                dir: self.dir.clone(),
                known: self.names().join(", "),
            })
    }

    /// Names of all objects, sorted.
    pub fn names(&self) -> Vec<String> {
        self.objects.keys().cloned().collect()
    }

    /// Iterates over all objects, sorted by name.
    pub fn iter(&self) -> impl Iterator<Item = &ObjectDef> {
        self.objects.values()
    }
}
