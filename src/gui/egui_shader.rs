//! The panels' shader: bevy_egui's own, with sRGB conversions a software renderer can afford.
//!
//! egui multiplies colours in gamma space, so its shader turns every texel from linear to
//! gamma and the result back, with `pow`, for every pixel of the window. Under lavapipe those
//! two conversions cost about a quarter of the panels' drawing. Here they are fits to the
//! exact curves, within half a level of an 8-bit value (checked against bevy_color's sRGB
//! functions below).

use bevy::prelude::*;
use bevy::shader::Shader;

/// sRGB gamma to linear above the linear segment: a quartic in the gamma value, lowest power
/// first (a weighted least-squares fit on 0.04045-1).
const LINEAR_FIT: [f32; 5] = [
    0.001_145_632,
    0.026_432_1,
    0.569_932_7,
    0.511_461_4,
    -0.109_587_5,
];

/// Linear to sRGB gamma above the linear segment: weights of x^(1/2), x^(1/4), x^(1/8) and a
/// constant (a least-squares fit on 0.0031308-1).
const GAMMA_FIT: [f32; 4] = [0.534_863_9, 0.975_429_3, -0.566_738_07, 0.056_565_29];

/// The shader's source with the fits' coefficients filled in.
fn source() -> String {
    let named = LINEAR_FIT
        .iter()
        .enumerate()
        .map(|(k, c)| (format!("LINEAR_FIT_{k}"), c))
        .chain(
            GAMMA_FIT
                .iter()
                .enumerate()
                .map(|(k, c)| (format!("GAMMA_FIT_{k}"), c)),
        );
    named.fold(include_str!("egui.wgsl").to_owned(), |s, (name, c)| {
        s.replace(&name, &format!("({c:?})"))
    })
}

/// Puts this shader in place of bevy_egui's; add it after `EguiPlugin`.
pub(super) struct EguiShaderPlugin;

impl Plugin for EguiShaderPlugin {
    fn build(&self, app: &mut App) {
        let shader = Shader::from_wgsl(source(), "src/gui/egui.wgsl");
        // inserting at a UUID handle cannot fail (bevy_asset's `Assets::insert`)
        let _ = app
            .world_mut()
            .resource_mut::<Assets<Shader>>()
            .insert(bevy_egui::render::EGUI_SHADER_HANDLE.id(), shader);
    }
}

/// What the shader computes, for the tests: gamma to linear.
#[cfg(test)]
fn linear_from_gamma(x: f32) -> f32 {
    if x < 0.04045 {
        return x / 12.92;
    }
    let c = LINEAR_FIT;
    c[0] + x * (c[1] + x * (c[2] + x * (c[3] + c[4] * x)))
}

/// What the shader computes, for the tests: linear to gamma.
#[cfg(test)]
fn gamma_from_linear(x: f32) -> f32 {
    if x < 0.003_130_8 {
        return x * 12.92;
    }
    let (s1, c) = (x.sqrt(), GAMMA_FIT);
    let s2 = s1.sqrt();
    c[0] * s1 + c[1] * s2 + c[2] * s2.sqrt() + c[3]
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::color::Srgba;

    /// Levels of an 8-bit value, 0-255.
    fn levels() -> impl Iterator<Item = f32> {
        (0..=255).map(|v| v as f32 / 255.0)
    }

    #[test]
    fn the_fits_stay_within_half_a_level_of_the_srgb_curves() {
        // to linear: judged where it shows, after the exact encoding back to gamma
        let to_linear = levels()
            .map(|g| (Srgba::gamma_function_inverse(linear_from_gamma(g)) - g).abs())
            .fold(0.0, f32::max);
        let to_gamma = levels()
            .map(|g| {
                let exact = Srgba::gamma_function(g);
                (gamma_from_linear(exact) - g).abs()
            })
            .fold(0.0, f32::max);
        assert!(
            to_linear * 255.0 < 0.2,
            "to linear: {} levels",
            to_linear * 255.0
        );
        assert!(
            to_gamma * 255.0 < 0.3,
            "to gamma: {} levels",
            to_gamma * 255.0
        );
        // a wrong coefficient is caught: pow's 2.2 instead of the fit is off by several levels
        let crude = levels()
            .map(|g| (Srgba::gamma_function_inverse(g.powf(2.2)) - g).abs())
            .fold(0.0, f32::max);
        assert!(crude * 255.0 > 1.0);
    }

    #[test]
    fn every_coefficient_is_filled_in() {
        let s = source();
        assert!(!s.contains("LINEAR_FIT") && !s.contains("GAMMA_FIT"));
        assert!(s.contains(&format!("({:?})", LINEAR_FIT[4])));
        assert!(s.contains("fn fs_main"));
    }
}
