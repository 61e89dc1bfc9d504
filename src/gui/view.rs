//! The scene view: the sim's bodies meshed from their object files, lights with shadows,
//! a ground grid, the orbit camera, and what an attempt shows (target, jitter arrow).

use std::f32::consts::FRAC_PI_2;

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy::window::PrimaryWindow;

use super::session::Session;
use crate::command::{self, UiCommand};
use crate::objects::{ObjectDef, Shape};
use crate::sim::{Destination, Ground, SimSettings, Theme};

/// Colours of the view's markers.
const TARGET: Color = Color::srgb(1.0, 0.85, 0.0);
const JITTER: Color = Color::srgb(1.0, 0.25, 0.8);

/// A mesh of an object's shape in its own frame (bevy's primitives where they match the
/// collider, the collider's hull otherwise).
pub fn mesh_of(shape: &Shape) -> Mesh {
    match shape {
        Shape::Cuboid { size } => Cuboid::new(size[0], size[1], size[2]).into(),
        Shape::Ball { diameter } => Sphere::new(diameter / 2.0).mesh().uv(32, 18),
        Shape::Cylinder { diameter, height } => Cylinder::new(diameter / 2.0, *height)
            .mesh()
            .resolution(48)
            .into(),
        Shape::Capsule { diameter, length } => {
            Capsule3d::new(diameter / 2.0, length - diameter).into()
        }
        Shape::Cone { diameter, height } => Cone::new(diameter / 2.0, *height).into(),
        Shape::ConvexHull { .. } | Shape::Ellipsoid { .. } | Shape::Mesh { .. } => {
            let (vertices, triangles) = crate::sim::geometry::trimesh(shape);
            let mut mesh = Mesh::new(
                bevy::mesh::PrimitiveTopology::TriangleList,
                bevy::asset::RenderAssetUsages::default(),
            );
            mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, vertices);
            mesh.insert_indices(bevy::mesh::Indices::U32(
                triangles.into_iter().flatten().collect(),
            ));
            mesh.duplicate_vertices();
            mesh.compute_flat_normals();
            mesh
        }
    }
}

fn material_of(def: &ObjectDef) -> ObjectMaterial {
    let [r, g, b] = def.colour;
    ObjectMaterial {
        colour: LinearRgba::from(Color::srgb(r, g, b)),
        perceptual_roughness: 0.6,
    }
}

/// The objects' material: bevy's PBR terms for one sun and the ambient light, without the
/// rest of its shader (see `object.wgsl`).
#[derive(Asset, TypePath, bevy::render::render_resource::AsBindGroup, Debug, Clone)]
pub struct ObjectMaterial {
    #[uniform(0)]
    colour: LinearRgba,
    #[uniform(1)]
    perceptual_roughness: f32,
}

impl Material for ObjectMaterial {
    fn fragment_shader() -> bevy::shader::ShaderRef {
        "embedded://stackplay/gui/object.wgsl".into()
    }
}

/// The ground's material: a flat colour darkened by the sun's shadow (see `ground.wgsl`).
#[derive(Asset, TypePath, bevy::render::render_resource::AsBindGroup, Debug, Clone)]
pub struct GroundMaterial {
    #[uniform(0)]
    colour: LinearRgba,
}

impl Material for GroundMaterial {
    fn fragment_shader() -> bevy::shader::ShaderRef {
        "embedded://stackplay/gui/ground.wgsl".into()
    }
}

/// Gives the sim's bodies their meshes when they appear (a new theme each episode).
#[allow(clippy::type_complexity)]
fn attach_meshes(
    mut commands: Commands,
    settings: Res<SimSettings>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ObjectMaterial>>,
    mut grounds: ResMut<Assets<GroundMaterial>>,
    added: Query<
        (Entity, Has<Theme>, Has<Destination>, Has<Ground>),
        Or<(Added<Theme>, Added<Destination>, Added<Ground>)>,
    >,
) {
    for (e, theme, dest, ground) in &added {
        let (mesh, material) = if theme {
            (mesh_of(&settings.theme.shape), material_of(&settings.theme))
        } else if dest {
            (
                mesh_of(&settings.destination.shape),
                material_of(&settings.destination),
            )
        } else if ground {
            // nothing lies below the ground for it to shadow, and as a caster it would fill
            // the whole shadow map every frame (a million depth pixels in software)
            commands.entity(e).insert((
                bevy::light::NotShadowCaster,
                Mesh3d(meshes.add(Cuboid::new(10.0, 1.0, 10.0))),
                MeshMaterial3d(grounds.add(GroundMaterial {
                    colour: LinearRgba::from(Color::srgb(0.86, 0.89, 0.87)),
                })),
            ));
            continue;
        } else {
            continue;
        };
        commands.entity(e).insert((
            Mesh3d(meshes.add(mesh)),
            MeshMaterial3d(materials.add(material)),
        ));
    }
}

/// The orbit camera's state.
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    pub focus: Vec3,
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
}

impl Default for Orbit {
    fn default() -> Self {
        Self {
            focus: Vec3::new(-0.12, 0.05, 0.0),
            yaw: 0.35,
            pitch: 0.5,
            distance: 0.75,
        }
    }
}

impl Orbit {
    fn transform(&self) -> Transform {
        let rot = Quat::from_euler(EulerRot::YXZ, self.yaw, -self.pitch, 0.0);
        Transform::from_translation(self.focus + rot * Vec3::new(0.0, 0.0, self.distance))
            .looking_at(self.focus, Vec3::Y)
    }
}

fn setup_view(
    mut commands: Commands,
    orbit: Res<Orbit>,
    mut egui: ResMut<bevy_egui::EguiGlobalSettings>,
) {
    // The panels get a camera of their own over the whole window, so the 3D camera can draw
    // only the part they leave free (bevy_egui's side_panel example).
    egui.auto_create_primary_context = false;
    // The panels' texture is never cleared nor blended onto the window (the 3D view or the
    // scene image lies under them): each clear or blend is one more pass over every pixel for
    // a software renderer.
    let panels = Camera {
        order: 1,
        clear_color: ClearColorConfig::None,
        output_mode: bevy::camera::CameraOutputMode::Write {
            blend_state: None,
            clear_color: ClearColorConfig::None,
        },
        ..default()
    };
    let mut view = Camera::default();
    super::resolution::set_view_output(&mut view, true);
    // Both draw into HDR (16-bit float) textures: lavapipe blends and copies those at about
    // two thirds of the cost of 8-bit sRGB ones (no sRGB decoding and encoding), and with one
    // format and target the two cameras share one texture.
    commands.spawn((
        bevy_egui::PrimaryEguiContext,
        Camera2d,
        bevy::camera::Hdr,
        bevy::render::view::Msaa::Off,
        bevy::camera::visibility::RenderLayers::none(),
        panels,
    ));
    // Cheap enough for a software renderer: no MSAA, no tonemapping LUT, one shadow cascade
    // that covers only the table-top scene.
    commands.spawn((
        Camera3d::default(),
        view,
        bevy::camera::Hdr,
        bevy::render::view::Msaa::Off,
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        bevy::light::ShadowFilteringMethod::Hardware2x2,
        orbit.transform(),
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        bevy::light::CascadeShadowConfigBuilder {
            num_cascades: 1,
            maximum_distance: 2.5,
            ..default()
        }
        .build(),
        Transform::from_xyz(1.0, 2.5, 1.5).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(bevy::light::DirectionalLightShadowMap { size: 1024 });
    commands.insert_resource(GlobalAmbientLight {
        color: Color::WHITE,
        brightness: 300.0,
        ..default()
    });
    commands.insert_resource(ClearColor(Color::srgb(0.16, 0.18, 0.22)));
}

/// Where a left press began, to tell a click from a drag.
#[derive(Resource, Default)]
struct Press(Option<Vec2>);

#[allow(clippy::too_many_arguments)]
fn orbit_camera(
    mut orbit: ResMut<Orbit>,
    mut press: ResMut<Press>,
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    window: Single<&Window, With<PrimaryWindow>>,
    mut commands: MessageWriter<UiCommand>,
) {
    let shift = keys.pressed(KeyCode::ShiftLeft) || keys.pressed(KeyCode::ShiftRight);
    let d = motion.delta;
    let left = buttons.pressed(MouseButton::Left);
    if buttons.pressed(MouseButton::Right) || (left && shift) {
        let rot = Quat::from_euler(EulerRot::YXZ, orbit.yaw, -orbit.pitch, 0.0);
        let scale = orbit.distance * 0.002;
        orbit.focus += rot * Vec3::new(-d.x * scale, d.y * scale, 0.0);
    } else if left {
        orbit.yaw -= d.x * 0.006;
        orbit.pitch = (orbit.pitch + d.y * 0.006).clamp(-0.2, 1.5);
    }
    if scroll.delta.y != 0.0 {
        orbit.distance = (orbit.distance * (1.0 - scroll.delta.y * 0.1)).clamp(0.15, 8.0);
    }
    if keys.just_pressed(KeyCode::KeyR) {
        *orbit = Orbit::default();
    }
    let cursor = window.cursor_position();
    if buttons.just_pressed(MouseButton::Left) && !shift {
        press.0 = cursor;
    }
    if buttons.just_released(MouseButton::Left)
        && let (Some(start), Some(end)) = (press.0.take(), cursor)
        && start.distance(end) < 4.0
    {
        commands.write(UiCommand::World(command::WorldCommand::ClickScreen(
            end.x, end.y,
        )));
    }
}

fn place_camera(orbit: Res<Orbit>, mut camera: Query<&mut Transform, With<Camera3d>>) {
    if orbit.is_changed() {
        for mut t in &mut camera {
            *t = orbit.transform();
        }
    }
}

/// The ground grid, the aimed-at target and the jitter arrow of the last release.
fn draw_markers(
    mut gizmos: Gizmos,
    session: Res<Session>,
    settings: Res<SimSettings>,
    cycle: Res<crate::sim::AttemptCycle>,
) {
    gizmos.grid(
        Isometry3d::new(
            Vec3::new(0.0, 0.0005, 0.0),
            Quat::from_rotation_x(-FRAC_PI_2),
        ),
        UVec2::splat(40),
        Vec2::splat(0.05),
        Color::srgba(1.0, 1.0, 1.0, 0.12),
    );
    if let Some(aim) = &session.aim {
        let target = settings.target_of(aim.action, &cycle.surface(&settings));
        gizmos.sphere(Isometry3d::from_translation(target), 0.006, TARGET);
        gizmos.line(target, target + Vec3::Y * 0.08, TARGET);
    }
    if let Some(r) = &session.released {
        gizmos.sphere(Isometry3d::from_translation(r.target), 0.004, TARGET);
        let len = r.jitter.length();
        if len > 0.0 {
            let from = r.release.translation;
            gizmos.arrow(from, from + r.jitter / len * 0.08, JITTER);
        }
    }
}

/// Turns the sun's shadows on or off (software renderers draw far faster without them).
pub fn set_shadows(world: &mut World, on: bool) {
    let mut q = world.query::<&mut DirectionalLight>();
    for mut l in q.iter_mut(world) {
        l.shadow_maps_enabled = on;
    }
}

/// The 3D scene of the workbench.
pub struct ViewPlugin;

/// The training world's theme, shown in place of the window's own while training runs.
#[derive(Component)]
struct TrainingTheme;

/// While training runs, shows the training world's theme where it is now (the window's
/// own theme hidden); afterwards, the window's own again.
fn show_training_world(
    mut commands: Commands,
    jobs: Res<super::jobs::Jobs>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ObjectMaterial>>,
    mut shown: Query<(Entity, &mut Transform), With<TrainingTheme>>,
    mut own: Query<&mut Visibility, With<Theme>>,
) {
    let training = jobs.running() == Some(super::jobs::JobKind::Train);
    let live = training
        .then(|| super::jobs::read(&jobs.train).live.clone())
        .flatten();
    for mut v in &mut own {
        v.set_if_neq(if live.is_some() {
            Visibility::Hidden
        } else {
            Visibility::Inherited
        });
    }
    match (live, shown.single_mut()) {
        (Some((_, pose)), Ok((_, mut t))) => *t = pose,
        (Some((def, pose)), Err(_)) => {
            commands.spawn((
                Mesh3d(meshes.add(mesh_of(&def.shape))),
                MeshMaterial3d(materials.add(material_of(&def))),
                pose,
                TrainingTheme,
            ));
        }
        (None, Ok((e, _))) => commands.entity(e).despawn(),
        (None, Err(_)) => {}
    }
}

impl Plugin for ViewPlugin {
    fn build(&self, app: &mut App) {
        bevy::shader::load_shader_library!(app, "sun.wgsl");
        bevy::asset::embedded_asset!(app, "ground.wgsl");
        bevy::asset::embedded_asset!(app, "object.wgsl");
        app.add_plugins(MaterialPlugin::<GroundMaterial>::default())
            .add_plugins(MaterialPlugin::<ObjectMaterial>::default())
            .init_resource::<Orbit>()
            .init_resource::<super::resolution::SceneRect>()
            .init_resource::<Press>()
            .init_resource::<super::resolution::RenderScale>()
            .init_resource::<super::resolution::SceneImage>()
            .add_systems(Startup, setup_view)
            .add_systems(
                Update,
                (
                    attach_meshes,
                    orbit_camera.run_if(not(bevy_egui::input::egui_wants_any_pointer_input)),
                    place_camera,
                    draw_markers,
                    show_training_world,
                    super::resolution::fit_view,
                )
                    .chain(),
            );
    }
}
