// The objects: bevy's PBR lighting for what this scene has (one sun with its shadow and the
// ambient light, a dielectric of one roughness), without the branches for everything else
// (clustered point and spot lights, environment maps, transmission, clearcoat), which a
// software renderer (lavapipe) runs on every pixel whether they are used or not. The terms
// are bevy's own: Burley diffuse, GGX specular with Smith visibility and Schlick Fresnel,
// the ambient light's split-sum approximation, the view's exposure.
#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings as view_bindings
#import stackplay::sun::sun_light

const PI: f32 = 3.141592653589793;

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> colour: vec4<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<uniform> perceptual_roughness: f32;

// bevy's EnvBRDFApprox (Karis' fit of the split-sum BRDF).
fn env_brdf(f0: vec3<f32>, roughness: f32, n_dot_v: f32) -> vec3<f32> {
    let c0 = vec4<f32>(-1.0, -0.0275, -0.572, 0.022);
    let c1 = vec4<f32>(1.0, 0.0425, 1.04, -0.04);
    let r = roughness * c0 + c1;
    let a004 = min(r.x * r.x, exp2(-9.28 * n_dot_v)) * r.x + r.y;
    let ab = max(vec2<f32>(-1.04, 1.04) * a004 + r.zw, vec2<f32>(0.00005));
    return f0 * ab.x + ab.y;
}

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
    let pr = clamp(perceptual_roughness, 0.089, 1.0);
    let roughness = pr * pr;
    // Burley diffuse
    let f90 = 0.5 + 2.0 * roughness * l_dot_h * l_dot_h;
    let fd = (1.0 + (f90 - 1.0) * pow(1.0 - n_dot_l, 5.0))
        * (1.0 + (f90 - 1.0) * pow(1.0 - n_dot_v, 5.0)) / PI;
    // GGX distribution, height-correlated Smith visibility, Schlick Fresnel
    let a2 = roughness * roughness;
    let d_den = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    let d = a2 / (PI * d_den * d_den);
    let vis = 0.5 / (n_dot_l * sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2)
        + n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2));
    let fresnel = f0 + (vec3<f32>(1.0) - f0) * pow(1.0 - l_dot_h, 5.0);
    let direct = (base * fd + d * vis * fresnel) * (*light).color.rgb * n_dot_l
        * sun_light(in.world_position, n);
    let ambient = (env_brdf(base, 1.0, n_dot_v) + env_brdf(f0, pr, n_dot_v))
        * view_bindings::lights.ambient_color.rgb;
    return vec4<f32>((direct + ambient) * view_bindings::view.exposure, 1.0);
}
