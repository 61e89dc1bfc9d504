// The ground: one flat colour, darkened where the sun's shadow falls. A software renderer
// (lavapipe) spends most of a frame shading the ground with bevy's full PBR shader; this
// costs a fraction of it. The shadow is one hardware 2x2 lookup in the sun's first cascade:
// bevy's `fetch_directional_shadow` also carries the soft-shadow (PCSS) search and the
// blend with a next cascade, and a software renderer runs both branches of an `if` under a
// mask, so those cost every pixel even though the scene uses neither (one cascade, no soft
// shadows).
#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings as view_bindings
#import bevy_pbr::mesh_view_types
#import bevy_pbr::shadow_sampling

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> colour: vec4<f32>;

// 1 where the sun reaches the point, 0 in the shadow of its first cascade.
fn sun_light(world_position: vec4<f32>, normal: vec3<f32>) -> f32 {
    let light = &view_bindings::lights.directional_lights[0];
    let cascade = &(*light).cascades[0];
    let offset = (*light).shadow_normal_bias * (*cascade).texel_size * normal
        + (*light).shadow_depth_bias * (*light).direction_to_light.xyz;
    let clip = (*cascade).clip_from_world * vec4<f32>(world_position.xyz + offset, 1.0);
    let ndc = clip.xyz / clip.w;
    let uv = ndc.xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5, 0.5);
    let lit = shadow_sampling::sample_shadow_map_hardware(
        uv, ndc.z, i32((*light).depth_texture_base_index));
    let view_z = dot(vec4<f32>(
        view_bindings::view.view_from_world[0].z,
        view_bindings::view.view_from_world[1].z,
        view_bindings::view.view_from_world[2].z,
        view_bindings::view.view_from_world[3].z
    ), world_position);
    let inside = all(abs(ndc.xy) <= vec2<f32>(1.0)) && ndc.z >= 0.0 && ndc.z <= 1.0
        && -view_z < (*cascade).far_bound;
    let on = view_bindings::lights.n_directional_lights > 0u
        && ((*light).flags & mesh_view_types::DIRECTIONAL_LIGHT_FLAGS_SHADOWS_ENABLED_BIT) != 0u;
    return select(1.0, lit, inside && on);
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let lit = sun_light(in.world_position, in.world_normal);
    return vec4<f32>(colour.rgb * (0.62 + 0.38 * lit), 1.0);
}
