//! The 3D view drawn at a fraction of the window's resolution (`--render-scale`, the scene
//! panel's "3D resolution"): a software renderer pays per pixel, so a view at half the
//! resolution costs about a quarter as much. Below 1 the 3D camera draws into an image of
//! the free rect's size times the scale, which the panels paint stretched over that rect;
//! at 1 it draws into the window directly, in the viewport the panels leave free.

use bevy::camera::{CameraOutputMode, ImageRenderTarget, RenderTarget, Viewport};
use bevy::prelude::*;
use bevy::render::render_resource::TextureFormat;
use bevy::window::{PrimaryWindow, WindowRef};

/// Where on the window the 3D view is drawn (logical pixels): what the panels leave free.
#[derive(Resource, Default)]
pub struct SceneRect(pub Option<Rect>);

/// A render scale outside [`RenderScale::MIN`, 1].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("render scale {0}: expected a number from {min} to 1", min = RenderScale::MIN)]
pub struct BadRenderScale(pub f32);

/// Fraction of the window's resolution the 3D view is drawn at, in [`RenderScale::MIN`, 1].
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct RenderScale(f32);

impl RenderScale {
    /// The smallest scale: below it the view is too coarse to judge an attempt by.
    pub const MIN: f32 = 0.25;

    /// A scale; errors outside [`Self::MIN`, 1] (and on NaN).
    pub fn new(scale: f32) -> Result<Self, BadRenderScale> {
        if (Self::MIN..=1.0).contains(&scale) {
            Ok(Self(scale))
        } else {
            Err(BadRenderScale(scale))
        }
    }

    /// The scale.
    pub fn get(self) -> f32 {
        self.0
    }

    /// Where a window point (logical pixels) lies in the 3D camera's own coordinates, for
    /// its `viewport_to_world`: the window's when it draws there, the image's otherwise.
    pub fn camera_point(self, at: Vec2, rect: Option<Rect>) -> Vec2 {
        match rect {
            Some(r) if self.0 < 1.0 => at - r.min,
            _ => at,
        }
    }
}

impl Default for RenderScale {
    fn default() -> Self {
        Self(1.0)
    }
}

/// The image the 3D camera draws into below scale 1, as the panels paint it.
#[derive(Resource, Default)]
pub struct SceneImage {
    image: Option<Handle<Image>>,
    /// The image's egui texture, for the panels to paint over the free rect.
    pub texture: Option<bevy_egui::egui::TextureId>,
}

/// Sets where the 3D camera's picture goes. At scale 1 it shares the panels' texture (both
/// HDR, one target): it clears it and draws the free rect, and the panels, painted over it,
/// alone copy it onto the window. Below scale 1 it writes its own image, which the panels
/// paint.
pub(super) fn set_view_output(view: &mut Camera, shared: bool) {
    view.output_mode = if shared {
        CameraOutputMode::Skip
    } else {
        CameraOutputMode::default()
    };
}

/// Fits the 3D camera's output to the rect the panels leave free, at the chosen scale.
pub(super) fn fit_view(
    (rect, scale): (Res<SceneRect>, Res<RenderScale>),
    window: Single<&Window, With<PrimaryWindow>>,
    camera: Single<(&mut Camera, &mut RenderTarget), With<Camera3d>>,
    (mut shown, mut textures): (ResMut<SceneImage>, ResMut<bevy_egui::EguiUserTextures>),
    mut images: ResMut<Assets<Image>>,
) {
    let Some(r) = rect.0 else { return };
    let (mut cam, mut target) = camera.into_inner();
    if scale.0 >= 1.0 {
        if let Some(old) = shown.image.take() {
            textures.remove_image(&old);
            shown.texture = None;
            *target = RenderTarget::Window(WindowRef::Primary);
            set_view_output(&mut cam, true);
        }
        return fit_window_viewport(r, &window, &mut cam);
    }
    let size = (r.size() * window.scale_factor() * scale.0)
        .round()
        .as_uvec2()
        .max(UVec2::ONE);
    let current = shown
        .image
        .as_ref()
        .and_then(|h| images.get(h))
        .map(|i| i.size());
    if current == Some(size) {
        return;
    }
    let handle = images.add(Image::new_target_texture(
        size.x,
        size.y,
        TextureFormat::Rgba8Unorm,
        Some(TextureFormat::Rgba8UnormSrgb),
    ));
    if let Some(old) = shown.image.replace(handle.clone()) {
        textures.remove_image(&old);
    }
    shown.texture = Some(textures.add_image(bevy_egui::EguiTextureHandle::Strong(handle.clone())));
    set_view_output(&mut cam, false);
    *target = RenderTarget::Image(ImageRenderTarget {
        handle,
        scale_factor: window.scale_factor() * scale.0,
    });
    cam.viewport = None;
}

/// The camera's viewport on the window: the free rect in physical pixels.
fn fit_window_viewport(r: Rect, w: &Window, cam: &mut Camera) {
    let full = UVec2::new(w.physical_width(), w.physical_height());
    let scale = w.scale_factor();
    let min = (r.min * scale)
        .as_uvec2()
        .min(full.saturating_sub(UVec2::ONE));
    let size = ((r.max * scale).as_uvec2().min(full) - min).max(UVec2::ONE);
    let same = cam
        .viewport
        .as_ref()
        .is_some_and(|v| v.physical_position == min && v.physical_size == size);
    if !same {
        cam.viewport = Some(Viewport {
            physical_position: min,
            physical_size: size,
            ..default()
        });
    }
}
