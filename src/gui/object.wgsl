// The objects: bevy's PBR lighting for what this scene has (one sun with its shadow and the
// ambient light, a dielectric of one roughness), without the branches for everything else
// (clustered point and spot lights, environment maps, transmission, clearcoat), which a
// software renderer (lavapipe) runs on every pixel whether they are used or not. The terms
// are bevy's own functions (`bevy_pbr::lighting`): Burley diffuse, GGX specular with Smith
// visibility and Schlick Fresnel, the ambient light's split-sum approximation, the view's
// exposure.
#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings as view_bindings
#import bevy_pbr::lighting::{
    D_GGX, EnvBRDFApprox, F_AB, F_Schlick, F_Schlick_vec, V_SmithGGXCorrelated,
    perceptualRoughnessToRoughness,
}
#import bevy_render::maths::PI
#import stackplay::sun::sun_light

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> colour: vec4<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<uniform> perceptual_roughness: f32;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let light = &view_bindings::lights.directional_lights[0];
    let n = normalize(in.world_normal);
    let v = normalize(view_bindings::view.world_position - in.world_position.xyz);
    let l = (*light).direction_to_light;
    let h = normalize(l + v);
    let n_dot_l = saturate(dot(n, l));
    let n_dot_v = max(dot(n, v), 0.0001);
    let n_dot_h = saturate(dot(n, h));
    let l_dot_h = saturate(dot(l, h));
    let base = colour.rgb;
    let f0 = vec3<f32>(0.04);
    let roughness = perceptualRoughnessToRoughness(perceptual_roughness);
    // Burley diffuse (bevy's `Fd_Burley`, which takes the whole lighting input)
    let f90 = 0.5 + 2.0 * roughness * l_dot_h * l_dot_h;
    let fd = F_Schlick(1.0, f90, n_dot_l) * F_Schlick(1.0, f90, n_dot_v) / PI;
    let specular = D_GGX(roughness, n_dot_h) * V_SmithGGXCorrelated(roughness, n_dot_v, n_dot_l)
        * F_Schlick_vec(f0, 1.0, l_dot_h);
    let direct = (base * fd + specular) * (*light).color.rgb * n_dot_l
        * sun_light(in.world_position, n);
    let ambient = (EnvBRDFApprox(base, F_AB(1.0, n_dot_v))
        + EnvBRDFApprox(f0, F_AB(perceptual_roughness, n_dot_v)))
        * view_bindings::lights.ambient_color.rgb;
    return vec4<f32>((direct + ambient) * view_bindings::view.exposure, 1.0);
}
