// The sun's shadow for the view's own materials (the ground, the objects): one hardware 2x2
// lookup in the sun's first cascade. bevy's `fetch_directional_shadow` also carries the
// soft-shadow (PCSS) search and the blend with a next cascade, and a software renderer
// (lavapipe) runs both sides of an `if` under a mask, so those cost every pixel even though
// the scene uses neither (one cascade, no soft shadows).
#define_import_path stackplay::sun

#import bevy_pbr::mesh_view_bindings as view_bindings
#import bevy_pbr::mesh_view_types
#import bevy_pbr::shadow_sampling
#import bevy_pbr::shadows::world_to_directional_light_local

// 1 where the sun reaches the point, 0 in the shadow of its first cascade.
fn sun_light(world_position: vec4<f32>, normal: vec3<f32>) -> f32 {
    let light = &view_bindings::lights.directional_lights[0];
    let cascade = &(*light).cascades[0];
    let offset = (*light).shadow_normal_bias * (*cascade).texel_size * normal
        + (*light).shadow_depth_bias * (*light).direction_to_light.xyz;
    // the shadow map's uv in xy, depth in z, w 0 outside the cascade's projection
    let local = world_to_directional_light_local(
        0u, 0u, vec4<f32>(world_position.xyz + offset, 1.0));
    let lit = shadow_sampling::sample_shadow_map_hardware(
        local.xy, local.z, i32((*light).depth_texture_base_index));
    let view_z = dot(vec4<f32>(
        view_bindings::view.view_from_world[0].z,
        view_bindings::view.view_from_world[1].z,
        view_bindings::view.view_from_world[2].z,
        view_bindings::view.view_from_world[3].z
    ), world_position);
    let inside = local.w != 0.0 && -view_z < (*cascade).far_bound;
    let on = view_bindings::lights.n_directional_lights > 0u
        && ((*light).flags & mesh_view_types::DIRECTIONAL_LIGHT_FLAGS_SHADOWS_ENABLED_BIT) != 0u;
    return select(1.0, lit, inside && on);
}
